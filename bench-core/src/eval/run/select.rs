//! A protocol's `[select]` table: only some episodes of its design, by the index each
//! has in the full list. It is how a lane keeps the episodes of a suite that tell
//! policies apart (`scenarios/protocols/ci.toml`) without a second way to name a route
//! or an offset: the design is the suite's, the list says which of its episodes run.

use serde::Deserialize;

use super::protocol::EpisodeSpec;

/// The `[select]` table.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectSection {
    /// Indices into the design's full episode list (towns x routes x offsets x seeds,
    /// nested in that order), ascending.
    pub episodes: Vec<usize>,
}

impl SelectSection {
    /// Why the list is unusable for a design of `full` episodes (None: it is fine).
    pub fn invalid(&self, full: usize) -> Option<String> {
        if self.episodes.is_empty() {
            return Some("names no episode".into());
        }
        if let Some(w) = self.episodes.windows(2).find(|w| w[0] >= w[1]) {
            return Some(format!(
                "must be ascending, each index once: {} is followed by {}",
                w[0], w[1]
            ));
        }
        let last = self.episodes[self.episodes.len() - 1];
        (last >= full).then(|| {
            format!(
                "index {last} is past the design's {full} episodes (0..={})",
                full - 1
            )
        })
    }

    /// The selected episodes of `all`, numbered anew from 0 (shards and run folders
    /// count a protocol's own episodes).
    pub fn apply(&self, all: Vec<EpisodeSpec>) -> Vec<EpisodeSpec> {
        let mut keep = self.episodes.iter().peekable();
        let mut out = Vec::with_capacity(self.episodes.len());
        for spec in all {
            if keep.peek() == Some(&&spec.index) {
                keep.next();
                out.push(EpisodeSpec {
                    index: out.len(),
                    ..spec
                });
            }
        }
        out
    }
}
