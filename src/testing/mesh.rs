//! Mesh generators for synthetic scenes: quads, grids, discs, boxes and spheres, with flat or
//! smooth normals.

use glam::Vec3;

/// A mesh as triangles with flat or smooth normals.
#[derive(Clone, Debug, Default)]
pub struct MeshData {
    pub positions: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    /// `None` writes a non-indexed primitive.
    pub indices: Option<Vec<u32>>,
    /// Optional TEXCOORD_1 (lightmap UVs to keep).
    pub uv1: Option<Vec<[f32; 2]>>,
}

impl MeshData {
    /// Axis-aligned quad in the plane through `center` spanned by `u` and `v`, facing u × v.
    pub fn quad(center: Vec3, u: Vec3, v: Vec3) -> Self {
        let n = u.cross(v).normalize();
        let p = [center - u - v, center + u - v, center + u + v, center - u + v];
        MeshData {
            positions: p.iter().map(|x| x.to_array()).collect(),
            normals: Some(vec![n.to_array(); 4]),
            indices: Some(vec![0, 1, 2, 0, 2, 3]),
            uv1: None,
        }
    }

    /// A quad split into `n × n` cells (finer triangles for the unwrapper and interpolation).
    pub fn grid(center: Vec3, u: Vec3, v: Vec3, n: u32) -> Self {
        let nrm = u.cross(v).normalize();
        let mut m = MeshData {
            normals: Some(Vec::new()),
            indices: Some(Vec::new()),
            ..Default::default()
        };
        for j in 0..=n {
            for i in 0..=n {
                let s = 2.0 * i as f32 / n as f32 - 1.0;
                let t = 2.0 * j as f32 / n as f32 - 1.0;
                m.positions.push((center + s * u + t * v).to_array());
                m.normals.as_mut().unwrap().push(nrm.to_array());
            }
        }
        let idx = m.indices.as_mut().unwrap();
        for j in 0..n {
            for i in 0..n {
                let a = j * (n + 1) + i;
                idx.extend([a, a + 1, a + n + 2, a, a + n + 2, a + n + 1]);
            }
        }
        m
    }

    /// A disc of `radius` in the plane y = `height`, facing `up` (+Y when true), as a fan of
    /// `segments` triangles.
    pub fn disc(radius: f32, height: f32, segments: u32, up: bool) -> Self {
        let mut m = MeshData {
            positions: vec![[0.0, height, 0.0]],
            normals: Some(vec![[0.0, if up { 1.0 } else { -1.0 }, 0.0]]),
            indices: Some(Vec::new()),
            uv1: None,
        };
        for k in 0..segments {
            let a = std::f32::consts::TAU * k as f32 / segments as f32;
            m.positions.push([radius * a.cos(), height, radius * a.sin()]);
            let n0 = m.normals.as_ref().unwrap()[0];
            m.normals.as_mut().unwrap().push(n0);
            let (b, c) = (1 + k, 1 + (k + 1) % segments);
            let idx = m.indices.as_mut().unwrap();
            if up {
                idx.extend([0, c, b])
            } else {
                idx.extend([0, b, c])
            }
        }
        m
    }

    /// Box with outward faces (or inward ones, for a room), each face its own 4 vertices.
    pub fn cuboid(min: Vec3, max: Vec3, inward: bool) -> Self {
        let c = 0.5 * (min + max);
        let h = 0.5 * (max - min);
        // (n, a, b) with a × b = n.
        let faces = [
            (Vec3::X, Vec3::Y, Vec3::Z),
            (Vec3::NEG_X, Vec3::Z, Vec3::Y),
            (Vec3::Y, Vec3::Z, Vec3::X),
            (Vec3::NEG_Y, Vec3::X, Vec3::Z),
            (Vec3::Z, Vec3::X, Vec3::Y),
            (Vec3::NEG_Z, Vec3::Y, Vec3::X),
        ];
        let mut m = MeshData {
            normals: Some(Vec::new()),
            indices: Some(Vec::new()),
            ..Default::default()
        };
        for (n, a, b) in faces {
            let (u, v) = if inward { (b * h, a * h) } else { (a * h, b * h) };
            let q = MeshData::quad(c + n * h, u, v);
            let base = m.positions.len() as u32;
            m.positions.extend(q.positions);
            m.normals.as_mut().unwrap().extend(q.normals.unwrap());
            m.indices
                .as_mut()
                .unwrap()
                .extend(q.indices.unwrap().iter().map(|i| i + base));
        }
        m
    }

    /// A UV sphere of `segments` around and `rings` from pole to pole, facing outward, or
    /// inward (the integrating sphere) when `inward`; smooth normals.
    pub fn sphere(center: Vec3, radius: f32, segments: u32, rings: u32, inward: bool) -> Self {
        let mut m = MeshData {
            normals: Some(Vec::new()),
            indices: Some(Vec::new()),
            ..Default::default()
        };
        for j in 0..=rings {
            let theta = std::f32::consts::PI * j as f32 / rings as f32;
            for i in 0..=segments {
                let phi = std::f32::consts::TAU * i as f32 / segments as f32;
                let d = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
                m.positions.push((center + radius * d).to_array());
                let n = if inward { -d } else { d };
                m.normals.as_mut().unwrap().push(n.to_array());
            }
        }
        let idx = m.indices.as_mut().unwrap();
        let row = segments + 1;
        for j in 0..rings {
            for i in 0..segments {
                let (a, b, c, d) = (j * row + i, j * row + i + 1, (j + 1) * row + i + 1, (j + 1) * row + i);
                // Outward: (a, b, c) runs counter-clockwise seen from outside. Pole rows have
                // one degenerate triangle each, which is skipped.
                let tris: [[u32; 3]; 2] = if inward {
                    [[a, c, b], [a, d, c]]
                } else {
                    [[a, b, c], [a, c, d]]
                };
                for (k, t) in tris.iter().enumerate() {
                    let degenerate = (j == 0 && k == 0) || (j == rings - 1 && k == 1);
                    if !degenerate {
                        idx.extend(t);
                    }
                }
            }
        }
        m
    }

    /// Drops normals, so the loader has to generate them.
    pub fn without_normals(mut self) -> Self {
        self.normals = None;
        self
    }

    /// Expands to a non-indexed primitive.
    pub fn unindexed(mut self) -> Self {
        if let Some(idx) = self.indices.take() {
            self.positions = idx.iter().map(|&i| self.positions[i as usize]).collect();
            self.normals = self.normals.map(|n| idx.iter().map(|&i| n[i as usize]).collect());
            self.uv1 = self.uv1.map(|u| idx.iter().map(|&i| u[i as usize]).collect());
        }
        self
    }

    /// Sets TEXCOORD_1.
    pub fn with_uv1(mut self, uv1: Vec<[f32; 2]>) -> Self {
        self.uv1 = Some(uv1);
        self
    }
}
