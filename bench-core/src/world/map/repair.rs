//! A pre-pass over the OpenDRIVE XML that works around two lane-graph faults of
//! `xodr` 0.8.0 on real maps (measured in docs/maps.md):
//!
//! * lane sections shorter than 1 mm (RoadRunner writes them at road ends) are dropped
//!   by the importer, which then links across them with the wrong lane id, so lanes link
//!   to an opposite-direction lane a whole road away;
//! * roads shorter than 1 mm bake no lanes at all and cut the lane graph.
//!
//! Both are repaired the same way: the degenerate span is stretched to
//! [`STRETCHED_M`] so the importer keeps it and follows the file's own links through it.
//! The neighbouring section gives up the millimetre, so no point of the map moves by more
//! than that. Every change is recorded as a [`RepairAction`].

use std::fmt;

/// Shortest span the importer keeps is 1 mm; stretch degenerate spans to this.
pub const STRETCHED_M: f64 = 1.5e-3;
const DROPPED_BELOW_M: f64 = 1e-3;

/// One change the pre-pass made to the document.
#[derive(Debug, Clone, PartialEq)]
pub enum RepairAction {
    /// A road shorter than 1 mm, stretched so it bakes lanes and keeps the graph connected.
    StretchedMicroRoad {
        /// The road's OpenDRIVE id.
        road_id: String,
        /// Its length before the repair, metres.
        length_m: f64,
    },
    /// A lane section shorter than 1 mm, widened by moving a section boundary.
    WidenedLaneSection {
        /// The road's OpenDRIVE id.
        road_id: String,
        /// The section's index on the road.
        section: usize,
        /// Its length before the repair, metres.
        length_m: f64,
    },
}

impl fmt::Display for RepairAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::StretchedMicroRoad { road_id, length_m } => write!(
                f,
                "road {road_id}: {:.1} um long, stretched to {:.1} mm so it keeps its lanes",
                length_m * 1e6,
                STRETCHED_M * 1e3
            ),
            Self::WidenedLaneSection {
                road_id,
                section,
                length_m,
            } => write!(
                f,
                "road {road_id}: lane section {section} is {:.3} mm long, widened to {:.1} mm so its lane links are kept",
                length_m * 1e3,
                STRETCHED_M * 1e3
            ),
        }
    }
}

/// The repaired document and what changed. A document that does not parse as XML is
/// returned unchanged: the importer reports the parse error with its own position.
pub fn repair(xml: &str) -> (String, Vec<RepairAction>) {
    let Ok(doc) = roxmltree::Document::parse(xml) else {
        return (xml.to_owned(), Vec::new());
    };
    let mut edits: Vec<(std::ops::Range<usize>, String)> = Vec::new();
    let mut actions = Vec::new();
    let num = |v: f64| format!("{v:.17e}");
    for road in doc.descendants().filter(|n| n.has_tag_name("road")) {
        let Some(length) = road
            .attribute("length")
            .and_then(|v| v.trim().parse::<f64>().ok())
        else {
            continue;
        };
        let road_id = road.attribute("id").unwrap_or("?").to_owned();
        if length < DROPPED_BELOW_M {
            let geometries: Vec<_> = road
                .descendants()
                .filter(|n| n.has_tag_name("geometry"))
                .collect();
            // Only the common case (one geometry record) is stretched; anything else is
            // left to the importer, which reports it.
            if let [geometry] = geometries.as_slice()
                && let (Some(road_len), Some(geo_len)) = (
                    road.attribute_node("length"),
                    geometry.attribute_node("length"),
                )
            {
                edits.push((road_len.range_value(), num(STRETCHED_M)));
                edits.push((geo_len.range_value(), num(STRETCHED_M)));
                actions.push(RepairAction::StretchedMicroRoad {
                    road_id,
                    length_m: length,
                });
            }
            continue;
        }
        widen_sections(road, &road_id, length, &mut edits, &mut actions);
    }
    if edits.is_empty() {
        return (xml.to_owned(), actions);
    }
    edits.sort_by_key(|(range, _)| range.start);
    let mut out = String::with_capacity(xml.len() + 64 * edits.len());
    let mut at = 0;
    for (range, text) in edits {
        out.push_str(&xml[at..range.start]);
        out.push_str(&text);
        at = range.end;
    }
    out.push_str(&xml[at..]);
    (out, actions)
}

/// Runs of consecutive tiny lane sections of `road` re-laid 1.5 mm apart, taking the room
/// from the section after the run (a run at a road's start) or else from the one before
/// it (a run at a road's end): the edits and what they did.
fn widen_sections(
    road: roxmltree::Node,
    road_id: &str,
    length: f64,
    edits: &mut Vec<(std::ops::Range<usize>, String)>,
    actions: &mut Vec<RepairAction>,
) {
    let num = |v: f64| format!("{v:.17e}");
    let Some(lanes) = road.children().find(|n| n.has_tag_name("lanes")) else {
        return;
    };
    let sections: Vec<_> = lanes
        .children()
        .filter(|n| n.has_tag_name("laneSection"))
        .collect();
    let starts: Vec<f64> = sections
        .iter()
        .map(|s| {
            s.attribute("s")
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or(0.0)
        })
        .collect();
    let end_of = |i: usize| starts.get(i + 1).copied().unwrap_or(length);
    let tiny = |i: usize| end_of(i) - starts[i] < DROPPED_BELOW_M && end_of(i) >= starts[i];
    // Runs of consecutive tiny sections are re-laid 1.5 mm apart, taking the room
    // from the section after the run (a run at a road's start) or else from the one
    // before it (a run at a road's end).
    let mut i = 0;
    while i < sections.len() {
        if !tiny(i) {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < sections.len() && tiny(j + 1) {
            j += 1;
        }
        let (a, b) = (starts[i], end_of(j));
        let need = (j - i + 1) as f64 * STRETCHED_M;
        let forward = j + 1 < sections.len() && end_of(j + 1) - (a + need) > DROPPED_BELOW_M;
        let backward = i > 0 && (b - need) - starts[i - 1] > DROPPED_BELOW_M;
        let new_starts: Vec<(usize, f64)> = if forward {
            (i + 1..=j + 1)
                .map(|k| (k, a + (k - i) as f64 * STRETCHED_M))
                .collect()
        } else if backward {
            (i..=j)
                .map(|k| (k, b - need + (k - i) as f64 * STRETCHED_M))
                .collect()
        } else {
            Vec::new()
        };
        if !new_starts.is_empty() {
            for (k, start) in new_starts {
                if let Some(attr) = sections[k].attribute_node("s") {
                    edits.push((attr.range_value(), num(start)));
                }
            }
            for (k, start) in starts.iter().enumerate().take(j + 1).skip(i) {
                actions.push(RepairAction::WidenedLaneSection {
                    road_id: road_id.to_string(),
                    section: k,
                    length_m: end_of(k) - start,
                });
            }
        }
        i = j + 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = r#"<OpenDRIVE><road id="7" length="0.0000050" junction="-1">
<planView><geometry s="0" x="0" y="0" hdg="0" length="0.0000050"><line/></geometry></planView>
<lanes><laneSection s="0"/></lanes></road>
<road id="8" length="10.0" junction="-1"><planView><geometry s="0" x="0" y="0" hdg="0" length="10.0"><line/></geometry></planView>
<lanes><laneSection s="0"/><laneSection s="9.9996"/></lanes></road>
<road id="9" length="10.0" junction="-1"><planView><geometry s="0" x="0" y="0" hdg="0" length="10.0"><line/></geometry></planView>
<lanes><laneSection s="0"/><laneSection s="0.0002"/></lanes></road></OpenDRIVE>"#;

    #[test]
    fn stretches_micro_roads_and_tiny_sections() {
        let (fixed, actions) = repair(DOC);
        assert_eq!(actions.len(), 3, "{actions:?}");
        let doc = roxmltree::Document::parse(&fixed).unwrap();
        let roads: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("road"))
            .collect();
        let len = |n: roxmltree::Node| n.attribute("length").unwrap().parse::<f64>().unwrap();
        assert!((len(roads[0]) - STRETCHED_M).abs() < 1e-12);
        let starts = |road: roxmltree::Node| -> Vec<f64> {
            road.descendants()
                .filter(|n| n.has_tag_name("laneSection"))
                .map(|n| n.attribute("s").unwrap().parse().unwrap())
                .collect()
        };
        // Tiny last section: its start moves back so it is 1.5 mm long.
        let s8 = starts(roads[1]);
        assert!((10.0 - s8[1] - STRETCHED_M).abs() < 1e-9, "{s8:?}");
        // Tiny first section: the next section's start moves forward.
        let s9 = starts(roads[2]);
        assert!((s9[1] - STRETCHED_M).abs() < 1e-9, "{s9:?}");
    }

    #[test]
    fn leaves_sound_documents_and_bad_xml_alone() {
        let sound = r#"<OpenDRIVE><road id="1" length="5"><lanes><laneSection s="0"/></lanes></road></OpenDRIVE>"#;
        assert_eq!(repair(sound), (sound.to_owned(), vec![]));
        let broken = "<OpenDRIVE><road";
        assert_eq!(repair(broken).0, broken);
    }
}
