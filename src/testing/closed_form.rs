//! Closed-form answers the tests hold the baker to (the [physics](crate::physics) page,
//! "Closed-form checks").

/// src/physics.md: E₁ = ρI[(2H² + h²)√(H² − h²) − 3H²h·arccos(h/H)] / (H² − h²)^{5/2}.
pub fn point_over_plane(rho: f64, i: f64, h: f64, big_h: f64) -> f64 {
    let d = big_h * big_h - h * h;
    rho * i * ((2.0 * big_h * big_h + h * h) * d.sqrt() - 3.0 * big_h * big_h * h * (h / big_h).acos()) / d.powf(2.5)
}

/// src/physics.md's integrating sphere: E₁ = ρ·Φ/A with Φ = 4πI.
pub fn integrating_sphere_e1(rho: f64, intensity: f64, area: f64) -> f64 {
    rho * 4.0 * std::f64::consts::PI * intensity / area
}

/// View factor from a receiver at height `h`, parallel to a rectangle [x0, x1] × [y0, y1] in
/// the receiver's own frame (origin under the receiver), by inclusion–exclusion of
/// src/physics.md's corner rectangles F(X, Y): signed corners make any offset exact.
pub fn rectangle_factor(x0: f64, x1: f64, y0: f64, y1: f64, h: f64) -> f64 {
    let corner = |a: f64, b: f64| {
        let (x, y) = (a.abs() / h, b.abs() / h);
        let f = (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
            + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan())
            / (2.0 * std::f64::consts::PI);
        f * a.signum() * b.signum()
    };
    corner(x1, y1) - corner(x0, y1) - corner(x1, y0) + corner(x0, y0)
}

/// The closed form at a receiver point (x, z) of `sun_over_square(side)`: the square's
/// radiosity B = 0.5 lx over its area, less the receiver's shadow.
pub fn sun_over_square_e1(side: f64, x: f64, z: f64) -> f64 {
    let b = 0.5;
    let h = 0.5 * side;
    b * (rectangle_factor(-1.0 - x, 1.0 - x, -1.0 - z, 1.0 - z, 1.0)
        - rectangle_factor(-h - x, h - x, -h - z, h - z, 1.0))
}
