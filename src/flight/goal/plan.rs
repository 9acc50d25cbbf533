//! QGroundControl `.plan` files (the JSON QGC saves: `fileType` "Plan", `mission.items`,
//! `mission.plannedHomePosition`; format in QGC's developer guide, "Plan File Format"), read
//! into a [`Route`] through the same item rule as a downloaded mission
//! ([`super::items::route_of_items`]).
//!
//! Read from each item: `type` (only "SimpleItem" is flown: a "ComplexItem" such as a survey is
//! expanded into simple items by QGC only when it uploads the plan), `command`, `frame`,
//! `params` (7 numbers, `null` for unset) and `autoContinue`. `Altitude`, `AltitudeMode` and
//! `AMSLAltAboveTerrain` are QGC's planning view of param7 and are not needed: qavoid holds one
//! altitude. `geoFence` and `rallyPoints` are not read (the fence qavoid keeps is its own,
//! `qavoid fly --world` / the autopilot's); a plan that holds fence polygons gets a warning.

use std::path::Path;

use qavoid_sitl::contract::config::{read_text, ConfigError};
use serde_json::Value;

use super::geo::{LatLon, MapProjection};
use super::items::{route_of_items, RawItem};
use super::route::Route;

#[derive(serde::Deserialize)]
struct PlanFile {
    #[serde(rename = "fileType")]
    file_type: String,
    mission: Mission,
    #[serde(rename = "geoFence", default)]
    geo_fence: Option<Value>,
}

#[derive(serde::Deserialize)]
struct Mission {
    items: Vec<Value>,
    #[serde(rename = "plannedHomePosition", default)]
    planned_home: Option<Vec<Option<f64>>>,
}

#[derive(serde::Deserialize)]
struct SimpleItem {
    command: u32,
    frame: u32,
    params: Vec<Option<f64>>,
    #[serde(rename = "autoContinue", default = "yes")]
    auto_continue: bool,
}

fn yes() -> bool {
    true
}

fn invalid(path: &Path, field: &str, value: impl ToString, allowed: impl ToString) -> ConfigError {
    ConfigError::Invalid {
        path: path.to_path_buf(),
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

/// Reads a `.plan` file into a route. Lat/lon items are projected about `vehicle_origin` when
/// known (the vehicle's home), else about the plan's `plannedHomePosition` (with a warning: the
/// vehicle's own home is what its local frame starts from).
pub fn load_plan(path: &Path, vehicle_origin: Option<LatLon>) -> Result<Route, ConfigError> {
    parse_plan(&read_text(path)?, path, vehicle_origin)
}

/// [`load_plan`] on text already read from `path`.
pub fn parse_plan(
    text: &str,
    path: &Path,
    vehicle_origin: Option<LatLon>,
) -> Result<Route, ConfigError> {
    let plan: PlanFile = serde_json::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: format!("not a QGroundControl plan (JSON with fileType and mission.items): {e}"),
    })?;
    if plan.file_type != "Plan" {
        return Err(invalid(
            path,
            "fileType",
            &plan.file_type,
            "must be \"Plan\" (save the mission from QGroundControl's Plan view)",
        ));
    }
    if plan.mission.items.is_empty() {
        return Err(invalid(
            path,
            "mission.items",
            "[]",
            "the plan has no mission items: add waypoints in QGroundControl",
        ));
    }
    let mut warnings = Vec::new();
    let origin = match vehicle_origin {
        Some(o) => o,
        None => planned_home(&plan, path, &mut warnings)?,
    };
    let items = plan
        .mission
        .items
        .iter()
        .enumerate()
        .map(|(i, v)| raw_item(v, &format!("mission.items[{i}]"), path))
        .collect::<Result<Vec<_>, _>>()?;
    let place = path.display().to_string();
    let mut route = route_of_items(&items, &MapProjection::new(origin), &place, None)
        .map_err(|e| invalid(path, &e.label, format!("MAV_CMD {}", e.command), e.problem))?;
    let has_fence = plan
        .geo_fence
        .as_ref()
        .and_then(|f| f.get("polygons").or(f.get("polygon")))
        .and_then(Value::as_array)
        .is_some_and(|p| !p.is_empty());
    if has_fence {
        warnings.push(format!(
            "{}: the plan's geofence is not read: qavoid keeps its own fence and the \
             autopilot its uploaded one",
            path.display()
        ));
    }
    warnings.append(&mut route.warnings);
    route.warnings = warnings;
    Ok(route)
}

/// Where the plan's items are placed from when the vehicle's home is not known: the plan's
/// `plannedHomePosition` (said in `warnings`: the vehicle's own home is what its local frame
/// starts from).
fn planned_home(
    plan: &PlanFile,
    path: &Path,
    warnings: &mut Vec<String>,
) -> Result<LatLon, ConfigError> {
    let Some(h) = &plan.mission.planned_home else {
        return Err(invalid(
            path,
            "mission.plannedHomePosition",
            "missing",
            "needed to place the items when the vehicle's home is not known",
        ));
    };
    let (Some(Some(lat_deg)), Some(Some(lon_deg))) = (h.first(), h.get(1)) else {
        return Err(invalid(
            path,
            "mission.plannedHomePosition",
            format!("{h:?}"),
            "must be [latitude, longitude, altitude]",
        ));
    };
    let ll = LatLon {
        lat_deg: *lat_deg,
        lon_deg: *lon_deg,
    };
    if let Some(problem) = ll.problem() {
        return Err(invalid(path, "mission.plannedHomePosition", ll, problem));
    }
    warnings.push(format!(
        "{}: positions are taken relative to the plan's planned home ({ll}), not the \
         vehicle's: connect to the vehicle to use its home",
        path.display()
    ));
    Ok(ll)
}

/// One item of the plan (`field`: where it is, `mission.items[i]`) as a raw mission item: a
/// SimpleItem with its 7 parameters (null: unset, NaN); a ComplexItem is refused.
fn raw_item(v: &Value, field: &str, path: &Path) -> Result<RawItem, ConfigError> {
    let kind = v.get("type").and_then(Value::as_str).unwrap_or("");
    match kind {
        "SimpleItem" => {}
        "ComplexItem" => {
            let what = v
                .get("complexItemType")
                .and_then(Value::as_str)
                .unwrap_or("complex item");
            return Err(invalid(
                path,
                field,
                what,
                "a ComplexItem (survey, corridor or structure scan) is expanded into \
                 waypoints only when QGroundControl uploads it: upload the plan to the \
                 vehicle and fly it with --mission",
            ));
        }
        other => {
            return Err(invalid(
                path,
                &format!("{field}.type"),
                format!("{other:?}"),
                "must be \"SimpleItem\" or \"ComplexItem\"",
            ))
        }
    }
    let s: SimpleItem =
        serde_json::from_value(v.clone()).map_err(|e| invalid(path, field, "(item)", e))?;
    if s.params.len() != 7 {
        return Err(invalid(
            path,
            &format!("{field}.params"),
            format!("{} values", s.params.len()),
            "must hold 7 values (param1..param7, null for unset)",
        ));
    }
    let mut params = [f64::NAN; 7];
    for (p, v) in params.iter_mut().zip(&s.params) {
        *p = v.unwrap_or(f64::NAN);
    }
    Ok(RawItem {
        command: s.command,
        frame: s.frame,
        params,
        autocontinue: s.auto_continue,
        label: field.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::goal::route::EndAction;

    fn plan_with(items: &str) -> String {
        format!(
            r#"{{"fileType":"Plan","version":1,"groundStation":"QGroundControl",
            "geoFence":{{"circles":[],"polygons":[],"version":2}},
            "rallyPoints":{{"points":[],"version":2}},
            "mission":{{"version":2,"firmwareType":12,"vehicleType":2,"cruiseSpeed":15,
            "hoverSpeed":5,"plannedHomePosition":[47.3977419,8.5455939,488],"items":[{items}]}}}}"#
        )
    }

    fn err(text: &str) -> String {
        parse_plan(text, Path::new("m.plan"), None)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn simple_items_become_a_route_about_the_planned_home() {
        let t = plan_with(
            r#"{"AMSLAltAboveTerrain":null,"Altitude":3,"AltitudeMode":1,"autoContinue":true,
               "command":22,"doJumpId":1,"frame":3,"params":[0,0,0,null,47.3977419,8.5455939,3],
               "type":"SimpleItem"},
               {"AMSLAltAboveTerrain":null,"Altitude":3,"AltitudeMode":1,"autoContinue":true,
               "command":16,"doJumpId":2,"frame":3,"params":[0,0,0,null,47.3978319,8.5455939,3],
               "type":"SimpleItem"},
               {"autoContinue":true,"command":20,"doJumpId":3,"frame":2,"params":[0,0,0,0,0,0,0],
               "type":"SimpleItem"}"#,
        );
        let r = parse_plan(&t, Path::new("m.plan"), None).unwrap();
        assert_eq!(r.takeoff_altitude_m, Some(3.0));
        assert_eq!(r.end, EndAction::Rtl);
        assert_eq!(r.waypoints.len(), 1);
        assert!(
            (r.waypoints[0].at.north_m - 10.0).abs() < 0.01,
            "{:?}",
            r.waypoints
        );
        assert!(r.warnings.iter().any(|w| w.contains("planned home")));
    }

    #[test]
    fn bad_plans_name_the_file_the_item_and_the_fix() {
        assert!(err("{").contains("m.plan") && err("{").contains("not a QGroundControl plan"));
        let m = err(r#"{"fileType":"Fence","mission":{"items":[]}}"#);
        assert!(m.contains("fileType") && m.contains("\"Plan\""), "{m}");
        assert!(err(&plan_with("")).contains("no mission items"));
        for (item, needles) in [
            (
                r#"{"type":"ComplexItem","complexItemType":"survey","version":5}"#,
                ["mission.items[0]", "--mission"],
            ),
            (
                r#"{"type":"SimpleItem","command":16,"frame":3,"params":[0,0,0]}"#,
                ["mission.items[0].params", "7 values"],
            ),
            (
                r#"{"type":"SimpleItem","frame":3,"params":[0,0,0,0,0,0,0]}"#,
                ["mission.items[0]", "command"],
            ),
            (
                r#"{"type":"SimpleItem","command":177,"frame":2,"params":[1,3,0,0,0,0,0]}"#,
                ["mission.items[0]", "unroll"],
            ),
            (
                r#"{"type":"Waypoint"}"#,
                ["mission.items[0].type", "SimpleItem"],
            ),
        ] {
            let m = err(&plan_with(item));
            assert!(needles.iter().all(|n| m.contains(n)), "{item}: {m}");
        }
    }
}
