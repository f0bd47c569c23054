//! `report.html`: the study's report as one self-contained page, the tables of
//! `report.md` and the charts inline (`eval::outputs::html`, as a run's report).

use super::{Charts, Files, Html, Markdown, Sink};
use crate::eval::outputs::html::{self, Media, Section};
use crate::study::StudyError;
use crate::study::results::StudyResults;

impl Sink for Html {
    fn files(&self, r: &StudyResults) -> Result<Files, StudyError> {
        let md = Markdown
            .files(r)?
            .into_iter()
            .map(|(_, b)| b)
            .collect::<Vec<_>>()
            .concat();
        let md = String::from_utf8_lossy(&md);
        // The markdown's own heading is the page's title.
        let body: String = md
            .lines()
            .filter(|l| !l.starts_with("# "))
            .collect::<Vec<_>>()
            .join("\n");
        let charts: String = Charts
            .files(r)?
            .into_iter()
            .filter(|(name, _)| name.ends_with(".svg"))
            .map(|(name, bytes)| {
                html::media(
                    &Media {
                        mime: "image/svg+xml",
                        bytes,
                    },
                    &name,
                )
            })
            .collect();
        let mut sections = vec![Section {
            heading: "Results".into(),
            html: html::markdown_tables(&body, "study"),
        }];
        if !charts.is_empty() {
            sections.push(Section {
                heading: "Charts".into(),
                html: format!("<div class=\"pictures\">{charts}</div>"),
            });
        }
        let page = html::page(
            &format!("Study {}", r.name()),
            &format!(
                "{} settings; made by roadtest {}",
                r.settings.len(),
                env!("CARGO_PKG_VERSION")
            ),
            &sections,
        );
        Ok(vec![("report.html".into(), page.into_bytes())])
    }
}
