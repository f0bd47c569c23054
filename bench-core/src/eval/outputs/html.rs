//! A run's report as one self-contained HTML page (`roadtest report`): tables of
//! estimates with their intervals, pictures and videos inline as data URIs, a sortable
//! episode table, provenance. No file, font or script is fetched from anywhere: the page
//! is the one file, and it opens from a CI artifact or an e-mail as it does here.
//! This module only writes markup; what goes in (which episodes, which videos) is the
//! caller's.

use std::fmt::Write as _;

use base64::Engine as _;

use crate::eval::run::record::EpisodeRecord;
use crate::eval::statistics::lane::success;
use crate::eval::statistics::summary::{Aggregate, METRICS};

/// Something to show inline: a video, an animation or a picture.
#[derive(Debug, Clone)]
pub struct Media {
    /// Its media type (`video/mp4`, `image/gif`, `image/svg+xml`, ...).
    pub mime: &'static str,
    /// The file's bytes.
    pub bytes: Vec<u8>,
}

/// One section of the page: a heading, and markup made by the functions here.
pub struct Section {
    /// The heading.
    pub heading: String,
    /// Its markup.
    pub html: String,
}

/// Text made safe for HTML.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn data_uri(m: &Media) -> String {
    format!(
        "data:{};base64,{}",
        m.mime,
        base64::engine::general_purpose::STANDARD.encode(&m.bytes)
    )
}

/// A video as a looping, muted `<video>` with controls; an animation or picture as `<img>`.
pub fn media(m: &Media, alt: &str) -> String {
    if m.mime.starts_with("video/") {
        format!(
            "<video class=\"film\" controls muted loop playsinline preload=\"auto\" src=\"{}\" title=\"{}\"></video>",
            data_uri(m),
            esc(alt)
        )
    } else {
        format!(
            "<img class=\"film\" src=\"{}\" alt=\"{}\">",
            data_uri(m),
            esc(alt)
        )
    }
}

/// A table the reader can sort by clicking a column's heading.
pub fn table(header: &[String], rows: &[Vec<String>], id: &str) -> String {
    let mut s = format!(
        "<div class=\"scroll\"><table class=\"sortable\" id=\"{}\"><thead><tr>",
        esc(id)
    );
    for h in header {
        let _ = write!(s, "<th>{}</th>", esc(h));
    }
    s.push_str("</tr></thead><tbody>");
    for row in rows {
        s.push_str("<tr>");
        for cell in row {
            let _ = write!(s, "<td>{}</td>", esc(cell));
        }
        s.push_str("</tr>");
    }
    s.push_str("</tbody></table></div>");
    s
}

fn fmt(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "-".into()
    }
}

/// The metrics `overall` has a value for, in [`METRICS`] order but for a recovery run's,
/// which lead (its route completion is of a short stretch, not a route).
pub fn shown_metrics(overall: &Aggregate) -> Vec<&'static str> {
    let mut shown: Vec<&'static str> = METRICS
        .iter()
        .map(|m| m.name)
        .filter(|n| overall.estimate(n).value.is_finite())
        .collect();
    let lead = |n: &&str| !n.starts_with("recovery_rate") && !n.starts_with("time_to_recover");
    shown.sort_by_key(lead);
    shown
}

/// The headline: each of `metrics` with its estimate and 95 % interval.
pub fn headline(overall: &Aggregate, metrics: &[&str], id: &str) -> String {
    let header = ["metric", "estimate", "95 % low", "95 % high"].map(String::from);
    let rows: Vec<Vec<String>> = metrics
        .iter()
        .map(|n| {
            let e = overall.estimate(n);
            vec![n.to_string(), fmt(e.value), fmt(e.lo), fmt(e.hi)]
        })
        .collect();
    table(&header, &rows, id)
}

/// One row per group (condition, town), one column per metric: "value [lo, hi]".
pub fn groups_table(
    first: &str,
    groups: &[(String, Aggregate)],
    metrics: &[&str],
    id: &str,
) -> String {
    let mut header = vec![first.to_string(), "episodes".into()];
    header.extend(metrics.iter().map(|m| m.to_string()));
    let rows: Vec<Vec<String>> = groups
        .iter()
        .map(|(name, a)| {
            let mut row = vec![name.clone(), a.episodes.to_string()];
            for m in metrics {
                let e = a.estimate(m);
                row.push(if e.lo.is_finite() {
                    format!("{} [{}, {}]", fmt(e.value), fmt(e.lo), fmt(e.hi))
                } else {
                    fmt(e.value)
                });
            }
            row
        })
        .collect();
    table(&header, &rows, id)
}

/// `records` grouped by town, each group's aggregate over its own clusters.
pub fn by_town(records: &[EpisodeRecord]) -> Vec<(String, Aggregate)> {
    let mut towns: Vec<&str> = Vec::new();
    for r in records {
        if !towns.contains(&r.town.as_str()) {
            towns.push(&r.town);
        }
    }
    towns
        .into_iter()
        .map(|t| {
            let g: Vec<&EpisodeRecord> = records.iter().filter(|r| r.town == t).collect();
            (t.to_string(), Aggregate::of(&g, true))
        })
        .collect()
}

/// The `n` worst episodes, worst first: failed before succeeded, then the least of the
/// route driven, then the most contacts and interventions, then by index.
pub fn worst(records: &[EpisodeRecord], n: usize) -> Vec<usize> {
    let mut ranked: Vec<&EpisodeRecord> = records.iter().collect();
    ranked.sort_by(|a, b| {
        let key = |r: &EpisodeRecord| (success(r), r.route_completion);
        let (ka, kb) = (key(a), key(b));
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(
                (b.collisions + b.collisions_vehicle + b.interventions)
                    .cmp(&(a.collisions + a.collisions_vehicle + a.interventions)),
            )
            .then(a.index.cmp(&b.index))
    });
    ranked.into_iter().take(n).map(|r| r.index).collect()
}

/// What an episode was, in a line: under its video.
pub fn caption(r: &EpisodeRecord) -> String {
    let mut s = format!(
        "episode {} · {} · {} · {} · route completion {:.3} · {} contacts · {} interventions",
        r.index,
        r.town,
        r.condition,
        r.outcome,
        r.route_completion,
        r.collisions + r.collisions_vehicle,
        r.interventions
    );
    if !r.failure_reason.is_empty() {
        let _ = write!(s, " · {}", r.failure_reason);
    }
    s
}

/// A line of markdown prose, escaped, with its `code` and **strong** spans marked up.
fn inline(text: &str) -> String {
    let mut out = String::new();
    for (i, part) in esc(text).split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{part}</code>");
        } else {
            for (j, p) in part.split("**").enumerate() {
                if j % 2 == 1 {
                    let _ = write!(out, "<strong>{p}</strong>");
                } else {
                    out.push_str(p);
                }
            }
        }
    }
    out
}

/// A markdown table (`compare --format md`) as an HTML table; other lines as paragraphs.
pub fn markdown_tables(md: &str, id: &str) -> String {
    let mut out = String::new();
    let mut rows: Vec<Vec<String>> = Vec::new();
    let cells = |line: &str| -> Vec<String> {
        line.trim()
            .trim_matches('|')
            .split('|')
            .map(|c| c.trim().replace('`', ""))
            .collect()
    };
    let mut k = 0;
    let mut flush = |rows: &mut Vec<Vec<String>>, out: &mut String| {
        if rows.len() > 1 {
            out.push_str(&table(&rows[0], &rows[1..], &format!("{id}-{k}")));
            k += 1;
        }
        rows.clear();
    };
    for line in md.lines() {
        let t = line.trim();
        if t.starts_with('|') {
            if t.chars().all(|c| matches!(c, '|' | '-' | ':' | ' ')) {
                continue;
            }
            rows.push(cells(t));
        } else {
            flush(&mut rows, &mut out);
            if !t.is_empty() {
                let _ = write!(out, "<p>{}</p>", inline(t.trim_start_matches('#').trim()));
            }
        }
    }
    flush(&mut rows, &mut out);
    out
}

/// The whole page.
pub fn page(title: &str, subtitle: &str, sections: &[Section]) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{}</title><style>{CSS}</style></head><body><header><h1>{}</h1><p>{}</p><nav>",
        esc(title),
        esc(title),
        esc(subtitle)
    );
    for (i, sec) in sections.iter().enumerate() {
        let _ = write!(s, "<a href=\"#s{i}\">{}</a>", esc(&sec.heading));
    }
    s.push_str("</nav></header><main>");
    for (i, sec) in sections.iter().enumerate() {
        let _ = write!(
            s,
            "<section id=\"s{i}\"><h2>{}</h2>{}</section>",
            esc(&sec.heading),
            sec.html
        );
    }
    let _ = writeln!(s, "</main><script>{SCRIPT}</script></body></html>");
    s
}

const CSS: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0;color:#1d1d22;background:#fafafa}\
header{background:#23232a;color:#f2f2f2;padding:14px 24px}header h1{margin:0;font-size:22px}header p{margin:4px 0 8px;color:#c8c8d0}\
nav a{color:#9cc8ff;margin-right:14px;font-size:14px;text-decoration:none}main{padding:8px 24px 40px}\
h2{font-size:18px;border-bottom:1px solid #ddd;padding-bottom:4px;margin-top:28px}\
.scroll{overflow-x:auto;max-height:560px;overflow-y:auto}table{border-collapse:collapse;font-size:13px;font-variant-numeric:tabular-nums}\
th,td{border:1px solid #ddd;padding:3px 8px;text-align:right;white-space:nowrap}th{background:#eef0f4;position:sticky;top:0}\
th{cursor:pointer;user-select:none}th[data-sorted=asc]::after{content:' \\25B2'}th[data-sorted=desc]::after{content:' \\25BC'}\
td:first-child,th:first-child{text-align:left}tbody tr:nth-child(even){background:#f3f4f7}\
.film{width:704px;max-width:100%;display:block;border:1px solid #ccc}figure{margin:0 0 18px}figcaption{font-size:13px;color:#444;margin-top:4px}\
.pair{display:flex;gap:12px;flex-wrap:wrap}.pair figure{flex:1 1 480px}.pair .film{width:100%}\
.pictures img{max-width:100%;margin:0 12px 12px 0;border:1px solid #ddd;background:#fff}pre{background:#f0f0f3;padding:10px;overflow-x:auto;font-size:12px}";

/// Sorting: a click on a heading sorts its table by that column (numbers as numbers,
/// "0.912 [0.88, 0.94]" by its first number), a second click the other way.
const SCRIPT: &str = r#"
(function () {
  function key(text) {
    var m = /^\s*(-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)/i.exec(text);
    return m ? parseFloat(m[1]) : null;
  }
  document.querySelectorAll('table.sortable').forEach(function (table) {
    var heads = table.tHead.rows[0].cells;
    Array.prototype.forEach.call(heads, function (th, col) {
      th.addEventListener('click', function () {
        var dir = th.getAttribute('data-sorted') === 'asc' ? 'desc' : 'asc';
        Array.prototype.forEach.call(heads, function (h) { h.removeAttribute('data-sorted'); });
        th.setAttribute('data-sorted', dir);
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (a, b) {
          var x = a.cells[col].textContent, y = b.cells[col].textContent;
          var kx = key(x), ky = key(y), c;
          if (kx !== null && ky !== null) c = kx - ky;
          else if (kx !== null) c = -1;
          else if (ky !== null) c = 1;
          else c = x.localeCompare(y);
          return dir === 'asc' ? c : -c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
})();
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped_everywhere_it_goes() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
        let t = table(&["<b>".into()], &[vec!["1 < 2".into()]], "t");
        assert!(t.contains("<th>&lt;b&gt;</th>") && t.contains("<td>1 &lt; 2</td>"));
        let p = page(
            "a<b",
            "c&d",
            &[Section {
                heading: "h>".into(),
                html: "<p>raw</p>".into(),
            }],
        );
        assert!(
            p.contains("<title>a&lt;b</title>")
                && p.contains("c&amp;d")
                && p.contains("<p>raw</p>")
        );
    }

    #[test]
    fn media_is_inline_and_videos_get_a_player() {
        let v = media(
            &Media {
                mime: "video/mp4",
                bytes: b"abc".to_vec(),
            },
            "ep 1",
        );
        assert!(v.starts_with("<video") && v.contains("src=\"data:video/mp4;base64,YWJj\""));
        let g = media(
            &Media {
                mime: "image/gif",
                bytes: b"ab".to_vec(),
            },
            "ep 2",
        );
        assert!(g.starts_with("<img") && g.contains("data:image/gif;base64,YWI="));
    }

    #[test]
    fn markdown_tables_become_tables_and_their_rule_is_dropped() {
        let md = "**A** vs B\n\n| metric | A | B |\n|---|---:|---:|\n| `x` | 1 | 2 |\n\nafter\n";
        let h = markdown_tables(md, "m");
        assert!(h.contains("<th>metric</th><th>A</th><th>B</th>"), "{h}");
        assert!(h.contains("<td>x</td><td>1</td><td>2</td>"), "{h}");
        assert!(!h.contains("---"));
        assert!(h.contains("<p>after</p>"));
        assert!(h.contains("<p><strong>A</strong> vs B</p>"), "{h}");
        assert_eq!(inline("a `b<c` d"), "a <code>b&lt;c</code> d");
    }

    #[test]
    fn the_worst_episodes_are_the_failed_ones_least_driven_first() {
        let mut rs: Vec<EpisodeRecord> = (0..4).map(|_| EpisodeRecord::default()).collect();
        for (i, (completed, completion)) in [(true, 1.0), (false, 0.5), (false, 0.2), (true, 1.0)]
            .into_iter()
            .enumerate()
        {
            rs[i].index = i;
            rs[i].route_completion = completion;
            rs[i].outcome = if completed {
                crate::eval::Outcome::Completed
            } else {
                crate::eval::Outcome::Timeout
            };
        }
        rs[3].collisions = 2;
        assert_eq!(worst(&rs, 3), vec![2, 1, 3]);
        assert_eq!(worst(&rs, 10).len(), 4);
    }
}
