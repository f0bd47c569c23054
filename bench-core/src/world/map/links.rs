//! The document's references, checked where the importer does not: a road link or
//! junction connection that names a road or junction the file does not hold, and a road
//! linked to itself. Each becomes a [`MapWarning`] naming the road or junction, so
//! `towns check` and every load report it (the lane graph then lacks that edge).

use std::collections::BTreeSet;

use super::MapWarning;

/// The broken references of OpenDRIVE text `xml` (none if it does not parse: the
/// importer's error says why).
pub fn check(xml: &str) -> Vec<MapWarning> {
    let Ok(doc) = roxmltree::Document::parse(xml) else {
        return Vec::new();
    };
    let elements = |tag: &str| -> BTreeSet<&str> {
        doc.descendants()
            .filter(|n| {
                n.has_tag_name(tag) && n.parent().is_some_and(|p| p.has_tag_name("OpenDRIVE"))
            })
            .filter_map(|n| n.attribute("id"))
            .collect()
    };
    let roads = elements("road");
    let junctions = elements("junction");
    let mut out = Vec::new();
    let mut warn = |kind: &str, message: String| {
        out.push(MapWarning {
            kind: kind.to_string(),
            message,
        })
    };
    for road in doc
        .root_element()
        .children()
        .filter(|n| n.has_tag_name("road"))
    {
        let id = road.attribute("id").unwrap_or("?");
        let links = road.children().filter(|n| n.has_tag_name("link"));
        for end in links.flat_map(|l| l.children()).filter(|n| n.is_element()) {
            let (Some(kind), Some(target)) =
                (end.attribute("elementType"), end.attribute("elementId"))
            else {
                continue;
            };
            let side = end.tag_name().name();
            match kind {
                "road" if target == id => {
                    warn("RoadSelfLink", format!("road {id}: its {side} is itself"))
                }
                "road" if !roads.contains(target) => warn(
                    "MissingLinkTarget",
                    format!("road {id}: its {side} is road {target}, which the file does not hold"),
                ),
                "junction" if !junctions.contains(target) => warn(
                    "MissingLinkTarget",
                    format!(
                        "road {id}: its {side} is junction {target}, which the file does not hold"
                    ),
                ),
                _ => {}
            }
        }
        if let Some(j) = road
            .attribute("junction")
            .filter(|j| *j != "-1" && !junctions.contains(j))
        {
            warn(
                "MissingLinkTarget",
                format!("road {id}: it lies in junction {j}, which the file does not hold"),
            );
        }
    }
    for junction in doc
        .root_element()
        .children()
        .filter(|n| n.has_tag_name("junction"))
    {
        let id = junction.attribute("id").unwrap_or("?");
        for c in junction.children().filter(|n| n.has_tag_name("connection")) {
            for attr in ["incomingRoad", "connectingRoad"] {
                if let Some(road) = c.attribute(attr).filter(|r| !roads.contains(r)) {
                    warn(
                        "MissingLinkTarget",
                        format!(
                            "junction {id}: a connection's {attr} is road {road}, which the file does not hold"
                        ),
                    );
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_targets_and_self_links_are_named() {
        let xml = r#"<OpenDRIVE>
  <road id="1" junction="-1"><link><predecessor elementType="road" elementId="1"/><successor elementType="junction" elementId="9"/></link></road>
  <road id="2" junction="5"><link><successor elementType="road" elementId="7"/><predecessor elementType="road" elementId="1"/></link></road>
  <junction id="4"><connection incomingRoad="1" connectingRoad="8"/></junction>
</OpenDRIVE>"#;
        let w: Vec<(String, String)> = check(xml)
            .into_iter()
            .map(|w| (w.kind, w.message))
            .collect();
        let has = |kind: &str, text: &str| w.iter().any(|(k, m)| k == kind && m == text);
        assert!(
            has("RoadSelfLink", "road 1: its predecessor is itself"),
            "{w:?}"
        );
        assert!(
            has(
                "MissingLinkTarget",
                "road 1: its successor is junction 9, which the file does not hold"
            ),
            "{w:?}"
        );
        assert!(
            has(
                "MissingLinkTarget",
                "road 2: its successor is road 7, which the file does not hold"
            ),
            "{w:?}"
        );
        assert!(
            has(
                "MissingLinkTarget",
                "road 2: it lies in junction 5, which the file does not hold"
            ),
            "{w:?}"
        );
        assert!(
            has(
                "MissingLinkTarget",
                "junction 4: a connection's connectingRoad is road 8, which the file does not hold"
            ),
            "{w:?}"
        );
        assert_eq!(w.len(), 5, "road 2's predecessor is fine: {w:?}");
    }
}
