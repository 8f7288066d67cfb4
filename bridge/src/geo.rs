//! Position on the map: the plant's flat-earth NED position about a home point, as geodetic
//! latitude and longitude on the WGS-84 ellipsoid.
//!
//! The plant flies over a flat earth (docs/model.md §1: NED inertial axes), so the conversion is
//! the local tangent-plane one, exact at the home point: a north displacement N moves the
//! latitude by N / R_N (meridian radius of curvature), an east one the longitude by
//! E / (R_E cos φ₀) (prime-vertical radius). Over the 15 km of a minute's flight at Mach 0.8
//! the flat earth itself departs from the ellipsoid by less than 20 m of height.

use schemas::config::Home;

/// WGS-84 semi-major axis, m.
const SEMI_MAJOR_M: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const ECCENTRICITY_SQUARED: f64 = 6.694_379_990_14e-3;

/// (latitude, longitude) in degrees of the NED point (north, east) m from `home`.
pub fn latitude_longitude(home: &Home, north_m: f64, east_m: f64) -> (f64, f64) {
    let (meridian, parallel) = radii(home);
    let latitude = home.latitude_deg + (north_m / meridian).to_degrees();
    let longitude = home.longitude_deg + (east_m / parallel).to_degrees();
    (latitude, wrap_degrees(longitude))
}

/// The meridian radius of curvature at home, and the radius of its parallel (the prime
/// vertical's times cos φ₀), m.
fn radii(home: &Home) -> (f64, f64) {
    let phi = home.latitude_deg.to_radians();
    let w = (1.0 - ECCENTRICITY_SQUARED * phi.sin().powi(2)).sqrt();
    (SEMI_MAJOR_M * (1.0 - ECCENTRICITY_SQUARED) / (w * w * w), SEMI_MAJOR_M / w * phi.cos())
}

/// The NED point (north, east) m from `home` of the latitude and longitude given in degrees:
/// the inverse of [`latitude_longitude`].
pub fn north_east(home: &Home, latitude_deg: f64, longitude_deg: f64) -> [f64; 2] {
    let (meridian, parallel) = radii(home);
    let east_deg = wrap_degrees(longitude_deg - home.longitude_deg);
    [(latitude_deg - home.latitude_deg).to_radians() * meridian, east_deg.to_radians() * parallel]
}

/// A longitude in (−180°, 180°].
fn wrap_degrees(longitude: f64) -> f64 {
    let wrapped = (longitude + 180.0).rem_euclid(360.0) - 180.0;
    if wrapped == -180.0 {
        180.0
    } else {
        wrapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_degree_of_latitude_and_longitude_at_the_equator_and_at_45_degrees() {
        let equator = Home { latitude_deg: 0.0, longitude_deg: 0.0, altitude_m: 0.0 };
        // A degree of latitude at the equator is 110 574 m, of longitude 111 320 m (WGS-84).
        let (lat, _) = latitude_longitude(&equator, 110_574.0, 0.0);
        assert!((lat - 1.0).abs() < 1e-4, "{lat}");
        let (_, lon) = latitude_longitude(&equator, 0.0, 111_319.5);
        assert!((lon - 1.0).abs() < 1e-5, "{lon}");
        // At 45°: a degree of longitude is 78 847 m.
        let mid = Home { latitude_deg: 45.0, longitude_deg: 179.5, altitude_m: 0.0 };
        let (_, lon) = latitude_longitude(&mid, 0.0, 78_847.0);
        assert!((lon - (-179.5)).abs() < 1e-4, "wraps past the antimeridian: {lon}");
    }

    #[test]
    fn north_east_inverts_latitude_longitude() {
        let home = Home::default();
        for (n, e) in [(0.0, 0.0), (40_000.0, -25_000.0), (-3.5, 12.25)] {
            let (lat, lon) = latitude_longitude(&home, n, e);
            let [n2, e2] = north_east(&home, lat, lon);
            assert!((n2 - n).abs() < 1e-6 && (e2 - e).abs() < 1e-6, "{n} {e}: {n2} {e2}");
        }
    }
}
