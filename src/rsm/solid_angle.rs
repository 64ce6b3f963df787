//! Exact solid angle of a pixel on an image plane at distance 1 ([physics](crate::physics), "Reflective shadow map"):
//! Δω = A(x0,y0) − A(x0,y1) − A(x1,y0) + A(x1,y1), A(x, y) = atan2(x·y, √(x² + y² + 1)).

fn area_element(x: f64, y: f64) -> f64 {
    (x * y).atan2((x * x + y * y + 1.0).sqrt())
}

/// Solid angle of the rectangle [x0, x1] × [y0, y1] on the plane z = 1.
pub fn rect_solid_angle(x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    (area_element(x0, y0) - area_element(x0, y1) - area_element(x1, y0) + area_element(x1, y1)).abs()
}

/// Solid angle of pixel (i, j) of an `n × n` perspective image with half-width `tan_half`.
pub fn pixel_solid_angle(i: u32, j: u32, n: u32, tan_half: f32) -> f64 {
    let s = tan_half as f64;
    let at = |k: u32| (2.0 * k as f64 / n as f64 - 1.0) * s;
    rect_solid_angle(at(i), at(i + 1), at(j), at(j + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cube_sums_to_four_pi() {
        let n = 64;
        let face: f64 = (0..n)
            .flat_map(|j| (0..n).map(move |i| pixel_solid_angle(i, j, n, 1.0)))
            .sum();
        assert!((6.0 * face - 4.0 * std::f64::consts::PI).abs() < 1e-9, "{}", 6.0 * face);
    }

    #[test]
    fn small_pixel_matches_cos_cubed_approximation() {
        // Δω ≈ a_pix·cos³α / f² for a small pixel at off-axis angle α.
        let (x, y, h) = (0.7f64, 0.2f64, 1e-4);
        let exact = rect_solid_angle(x - h, x + h, y - h, y + h);
        let cos = 1.0 / (1.0 + x * x + y * y).sqrt();
        let approx = 4.0 * h * h * cos.powi(3);
        assert!((exact / approx - 1.0).abs() < 1e-6);
    }
}
