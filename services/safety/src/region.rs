//! The operating region's geometry, in the navigation frame's north-east plane.

/// The distance between two north-east points (m).
pub fn distance_m(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Whether (`north_m`, `east_m`) lies inside `polygon` (north-east corners, in order, either
/// way round), by the even-odd rule; an empty polygon contains everything.
pub fn inside_polygon(polygon: &[[f64; 2]], north_m: f64, east_m: f64) -> bool {
    if polygon.len() < 3 {
        return true;
    }
    let mut inside = false;
    let mut j = polygon.len() - 1;
    for i in 0..polygon.len() {
        let ([ni, ei], [nj, ej]) = (polygon[i], polygon[j]);
        if (ei > east_m) != (ej > east_m) && north_m < (nj - ni) * (east_m - ei) / (ej - ei) + ni {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_in_and_out_of_a_concave_polygon() {
        // An L: the square [0, 10]² less its north-east quarter.
        let l = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 5.0],
            [5.0, 5.0],
            [5.0, 10.0],
            [0.0, 10.0],
        ];
        assert!(inside_polygon(&l, 2.0, 2.0));
        assert!(inside_polygon(&l, 8.0, 2.0));
        assert!(inside_polygon(&l, 2.0, 8.0));
        assert!(!inside_polygon(&l, 8.0, 8.0), "the missing quarter");
        assert!(!inside_polygon(&l, -1.0, 2.0));
        assert!(!inside_polygon(&l, 2.0, 11.0));
        assert!(inside_polygon(&[], 1e6, 1e6));
        assert_eq!(distance_m([3.0, 0.0], [0.0, 4.0]), 5.0);
    }
}
