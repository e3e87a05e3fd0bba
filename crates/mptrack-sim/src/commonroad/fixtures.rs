//! Scenario texts and helpers the tests of the commonroad files share.

use super::CommonRoadError;
use super::read::parse;

pub(super) const SHIPPED: &str =
    include_str!("../../../../scenarios/commonroad/curved_lane_change.xml");

/// A straight lanelet from x0 to x1 between y = lo and y = hi.
pub(super) fn lanelet_xml(id: i64, x0: f64, x1: f64, lo: f64, hi: f64, extra: &str) -> String {
    let b = |y: f64| {
        format!(
            "<point><x>{x0}</x><y>{y}</y></point><point><x>{}</x><y>{y}</y></point><point><x>{x1}</x><y>{y}</y></point>",
            0.5 * (x0 + x1)
        )
    };
    format!(
        "<lanelet id=\"{id}\"><leftBound>{}</leftBound><rightBound>{}</rightBound>{extra}</lanelet>\n",
        b(hi),
        b(lo)
    )
}

pub(super) fn state_xml(t: i64, x: f64, y: f64, psi: f64, v: f64) -> String {
    format!(
        "<time><exact>{t}</exact></time><position><point><x>{x}</x><y>{y}</y></point></position>\
         <orientation><exact>{psi}</exact></orientation><velocity><exact>{v}</exact></velocity>"
    )
}

/// Two straight lanes of 3.5 m, two columns (0..100, 100..200 m): lane 0 = 1, 2; lane
/// 1 = 3, 4. `obstacles` and `goal` are inserted as given.
pub(super) fn two_lanes(obstacles: &str, goal: &str) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<commonRoad timeStepSize=\"0.1\" commonRoadVersion=\"2020a\" benchmarkID=\"ZAM_Test-1_1_T-1\">\n",
    );
    let adj = |l: Option<i64>, r: Option<i64>| {
        let mut e = String::new();
        if let Some(l) = l {
            e += &format!("<adjacentLeft ref=\"{l}\" drivingDir=\"same\"/>");
        }
        if let Some(r) = r {
            e += &format!("<adjacentRight ref=\"{r}\" drivingDir=\"same\"/>");
        }
        e
    };
    s += &lanelet_xml(
        1,
        0.0,
        100.0,
        0.0,
        3.5,
        &format!("<successor ref=\"2\"/>{}", adj(Some(3), None)),
    );
    s += &lanelet_xml(
        2,
        100.0,
        200.0,
        0.0,
        3.5,
        &format!("<predecessor ref=\"1\"/>{}", adj(Some(4), None)),
    );
    s += &lanelet_xml(
        3,
        0.0,
        100.0,
        3.5,
        7.0,
        &format!("<successor ref=\"4\"/>{}", adj(None, Some(1))),
    );
    s += &lanelet_xml(
        4,
        100.0,
        200.0,
        3.5,
        7.0,
        &format!("<predecessor ref=\"3\"/>{}", adj(None, Some(2))),
    );
    s += obstacles;
    s += &format!(
        "<planningProblem id=\"7\"><initialState>{}</initialState>{goal}</planningProblem>\n</commonRoad>\n",
        state_xml(0, 11.42, 1.75, 0.0, 20.0)
    );
    s
}

pub(super) const GOAL_LANELET_4: &str = "<goalState><time><intervalStart>20</intervalStart><intervalEnd>80</intervalEnd></time>\
    <position><lanelet ref=\"4\"/></position></goalState>";

pub(super) fn err(text: &str) -> CommonRoadError {
    parse(text)
        .and_then(|d| d.road_layout().map(|_| d))
        .unwrap_err()
}
