//! Spatial look-ups on the sphere used while building a database: a hash grid of unit vectors
//! in 3-D cells of one chord, so every star within that chord of a point is in the 27 cells
//! around it. The database file itself uses declination bands (`db`), which can be laid out
//! flat for memory-mapping; this one is only held in memory.

use std::collections::HashMap;

use nalgebra::Vector3;

pub(crate) struct SphereGrid {
    cell: f64,
    map: HashMap<(i32, i32, i32), Vec<u32>>,
}

impl SphereGrid {
    /// A grid for neighbour searches up to `max_angle` rad.
    pub fn new(max_angle: f64) -> Self {
        Self {
            cell: (2.0 * (0.5 * max_angle.min(std::f64::consts::PI)).sin()).max(1e-9),
            map: HashMap::new(),
        }
    }

    fn key(&self, v: &Vector3<f64>) -> (i32, i32, i32) {
        (
            (v.x / self.cell).floor() as i32,
            (v.y / self.cell).floor() as i32,
            (v.z / self.cell).floor() as i32,
        )
    }

    pub fn insert(&mut self, v: &Vector3<f64>, id: u32) {
        let k = self.key(v);
        self.map.entry(k).or_default().push(id);
    }

    /// Calls `f` with every id inserted in the cells around `v` (a superset of those within
    /// the grid's angle); `f` returning `false` stops the walk.
    pub fn around(&self, v: &Vector3<f64>, mut f: impl FnMut(u32) -> bool) {
        let (a, b, c) = self.key(v);
        for da in -1..=1 {
            for db in -1..=1 {
                for dc in -1..=1 {
                    if let Some(ids) = self.map.get(&(a + da, b + db, c + dc)) {
                        for &id in ids {
                            if !f(id) {
                                return;
                            }
                        }
                    }
                }
            }
        }
    }
}
