//! A live client's filter: which classes, and which site-frame x–y box, it wants to see.
//!
//! Parsed once per connection from the query (`class=person,truck`, `bbox=minx,miny,maxx,maxy`) and
//! refused with a message before the websocket upgrade when it cannot be right.

use std::collections::HashSet;

use crate::twin::{FusedPosition, FusedStep};

/// Most classes one filter may name.
const MAX_CLASSES: usize = 64;

/// See the module docs. The default keeps everything.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    classes: Option<HashSet<String>>,
    /// `[min_x, min_y, max_x, max_y]`, site frame, metres, inclusive.
    bbox: Option<[f64; 4]>,
}

impl Filter {
    /// Parses the query values; `Err` says what is wrong.
    pub fn parse(class: Option<&str>, bbox: Option<&str>) -> Result<Filter, String> {
        let classes = class
            .map(|text| {
                let names: HashSet<String> = text.split(',').map(|c| c.trim().to_string()).collect();
                if names.iter().any(|c| c.is_empty() || c.len() > 64 || c.chars().any(char::is_control)) {
                    return Err(format!("class must be comma-separated class names such as person,truck, not `{text}`"));
                }
                if names.len() > MAX_CLASSES {
                    return Err(format!("class names at most {MAX_CLASSES} classes"));
                }
                Ok(names)
            })
            .transpose()?;
        let bbox = bbox
            .map(|text| {
                let v: Vec<f64> = text.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bbox_error(text))?;
                match v[..] {
                    [x0, y0, x1, y1] if v.iter().all(|x| x.is_finite()) && x0 <= x1 && y0 <= y1 => Ok([x0, y0, x1, y1]),
                    _ => Err(bbox_error(text)),
                }
            })
            .transpose()?;
        Ok(Filter { classes, bbox })
    }

    /// True when the filter keeps every object.
    pub fn is_empty(&self) -> bool {
        self.classes.is_none() && self.bbox.is_none()
    }

    /// Whether `object` passes.
    pub fn keeps(&self, object: &FusedPosition) -> bool {
        let class_ok = self.classes.as_ref().is_none_or(|c| c.contains(&object.class));
        let [x, y, _] = object.position;
        let box_ok = self.bbox.is_none_or(|[x0, y0, x1, y1]| (x0..=x1).contains(&x) && (y0..=y1).contains(&y));
        class_ok && box_ok
    }

    /// `step` with only the objects that pass.
    pub fn apply(&self, step: &FusedStep) -> FusedStep {
        FusedStep {
            site_id: step.site_id.clone(),
            t: step.t,
            map_version: step.map_version,
            objects: step.objects.iter().filter(|o| self.keeps(o)).cloned().collect(),
        }
    }
}

fn bbox_error(text: &str) -> String {
    format!("bbox must be four finite site-frame metres minx,miny,maxx,maxy with min ≤ max, not `{text}`")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(class: &str, x: f64, y: f64) -> FusedPosition {
        FusedPosition {
            id: "obj_1".into(),
            class: class.into(),
            position: [x, y, 0.0],
            wgs84: [0.0; 3],
            covariance: [[0.0; 3]; 3],
            velocity: [0.0; 3],
            method: "raymarch".into(),
            predicted: false,
            degraded: false,
            sources: vec![],
        }
    }

    #[test]
    fn keeps_the_named_classes_inside_the_box() {
        let f = Filter::parse(Some("person, truck"), Some("0,0,10,5")).unwrap();
        assert!(f.keeps(&object("person", 0.0, 5.0)));
        assert!(f.keeps(&object("truck", 10.0, 0.0)));
        assert!(!f.keeps(&object("person", 10.5, 1.0)));
        assert!(!f.keeps(&object("equipment", 1.0, 1.0)));
        assert!(Filter::parse(None, None).unwrap().is_empty());
    }

    #[test]
    fn refuses_malformed_filters() {
        for (class, bbox) in [(Some(""), None), (Some("person,,truck"), None), (None, Some("1,2,3")), (None, Some("0,0,nan,1")), (None, Some("5,0,1,1")), (None, Some("a,b,c,d"))] {
            assert!(Filter::parse(class, bbox).is_err(), "{class:?} {bbox:?}");
        }
    }
}
