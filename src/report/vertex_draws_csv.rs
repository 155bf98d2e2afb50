//! `vertex_draws.csv`: the model vertices a protocol that draws them
//! (`densefusion` per frame, `pvn3d` per object) scored each object with,
//! so that any other implementation can score on exactly the same points.
//! One row per draw: `scene_id,im_id,obj_id,vertices`, the ids empty for a
//! draw per object, `vertices` the space-separated indices into the
//! model's vertex list (file order, from 0), increasing.

use std::fmt::Write;

use super::{RunContext, RunReport};
use crate::error::Result;

/// The drawn vertices of a run.
pub struct VertexDrawsCsv;

impl RunReport for VertexDrawsCsv {
    fn file_name(&self) -> &'static str {
        "vertex_draws.csv"
    }

    fn applies(&self, run: &RunContext) -> bool {
        run.evaluation.settings.points.is_drawn()
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let mut out = String::from("scene_id,im_id,obj_id,vertices\n");
        for draw in &run.evaluation.vertex_draws {
            let (scene, image) = draw.image.map_or((String::new(), String::new()), |i| {
                (i.scene_id.to_string(), i.im_id.to_string())
            });
            let vertices: Vec<String> = draw.vertices.iter().map(usize::to_string).collect();
            // Writing to a String cannot fail.
            let _ = writeln!(
                out,
                "{scene},{image},{},{}",
                draw.obj_id,
                vertices.join(" ")
            );
        }
        Ok(out.into_bytes())
    }
}
