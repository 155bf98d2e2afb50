//! The layouts a synthetic dataset can imitate (`synth --style`): LINEMOD
//! (the default), T-LESS and YCB-Video, each with the dataset's own object
//! ids, split folders, camera file, image size, scene ids and depth units,
//! so that the official toolkit reads it under that dataset's name.

use super::SynthObject;
use crate::dataset::DatasetKind;
use crate::error::{Error, Result};
use crate::math::{Camera, Matrix3};

/// Which dataset a synthetic dataset imitates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SynthStyle {
    /// BOP `lm` (LM-O's object ids): 640 x 480, the LINEMOD camera, depth
    /// in mm, scenes 1 and 2 in `test/`.
    #[default]
    Linemod,
    /// T-LESS: 720 x 540, a Primesense-like camera whose principal point
    /// moves from image to image (as T-LESS's per-image `cam_K` does),
    /// depth in 0.1 mm, scenes 1 and 2 in `test_primesense/`, object ids 1
    /// to 6 (every T-LESS object is symmetric in the toolkit's list).
    Tless,
    /// YCB-Video: 640 x 480, the UW camera (`camera_uw.json`), depth in
    /// 0.1 mm, test scenes 48 and 49, object ids of YCB-Video chosen so that
    /// the toolkit's symmetric list and PoseCNN's differ on them (the can is
    /// 1, master chef can, symmetric for BOP only; the box 16, wood block,
    /// symmetric for both).
    Ycbv,
}

impl SynthStyle {
    /// Every style.
    pub const ALL: [SynthStyle; 3] = [SynthStyle::Linemod, SynthStyle::Tless, SynthStyle::Ycbv];

    /// The name on the command line: the dataset kind (`lm`, `tless`, `ycbv`).
    pub fn name(self) -> &'static str {
        self.kind().name()
    }

    /// Parses a name of [`SynthStyle::name`].
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|s| s.name().eq_ignore_ascii_case(name))
            .ok_or_else(|| {
                Error::unknown_name("synth style", name, "styles", &Self::ALL.map(Self::name))
            })
    }

    /// The dataset kind it imitates.
    pub fn kind(self) -> DatasetKind {
        match self {
            SynthStyle::Linemod => DatasetKind::LM,
            SynthStyle::Tless => DatasetKind::TLESS,
            SynthStyle::Ycbv => DatasetKind::YCBV,
        }
    }

    /// The object ids of the six synthetic shapes, in their order (L-block,
    /// mug, wedge, duck, box, can).
    pub fn object_ids(self) -> [u32; 6] {
        match self {
            SynthStyle::Linemod => [1, 5, 6, 8, 10, 11],
            SynthStyle::Tless => [1, 2, 3, 4, 5, 6],
            SynthStyle::Ycbv => [2, 14, 6, 11, 16, 1],
        }
    }

    /// The objects of the dataset that no image shows: the toolkit loads
    /// the model of every object id its catalogue lists, so the T-LESS and
    /// YCB-Video styles have one for each (the shapes in turn, scaled by
    /// 0.7 to 1.0, with their symmetries scaled alike). The LINEMOD style
    /// keeps its six models, as it always had.
    pub(super) fn unseen_objects(self, shown: &[SynthObject]) -> Vec<SynthObject> {
        if self == SynthStyle::Linemod {
            return Vec::new();
        }
        let ids = self.kind().params().object_ids.ids();
        ids.filter(|id| shown.iter().all(|o| o.id != *id))
            .map(|id| {
                let shape = &shown[id as usize % shown.len()];
                let scale = 0.7 + 0.1 * f64::from(id % 4);
                let round = |v: f64| f64::from((v * scale) as f32);
                let mut mesh = shape.mesh.clone();
                for v in &mut mesh.vertices {
                    *v = v.map(round);
                }
                let mut symmetries_discrete = shape.symmetries_discrete.clone();
                for m in &mut symmetries_discrete {
                    for i in [3, 7, 11] {
                        m[i] = round(m[i]);
                    }
                }
                let symmetries_continuous = shape
                    .symmetries_continuous
                    .iter()
                    .map(|&(axis, offset)| (axis, offset.map(round)))
                    .collect();
                SynthObject {
                    id,
                    name: shape.name,
                    mesh,
                    symmetries_discrete,
                    symmetries_continuous,
                }
            })
            .collect()
    }

    /// The test scenes: the one-object scene and the cluttered one.
    pub fn test_scene_ids(self) -> [u32; 2] {
        match self {
            SynthStyle::Ycbv => [48, 49],
            _ => [1, 2],
        }
    }

    /// The camera of image `im_id` (T-LESS's principal point moves by up
    /// to 1.5 px from image to image).
    pub fn camera(self, im_id: u32) -> Camera {
        match self {
            SynthStyle::Linemod => Camera::linemod(),
            SynthStyle::Tless => {
                let shift = f64::from(im_id % 5) * 0.75 - 1.5;
                Camera {
                    k: Matrix3::new(
                        1075.65091572,
                        0.0,
                        373.06888344 + shift,
                        0.0,
                        1073.90347929,
                        257.72159802 - shift,
                        0.0,
                        0.0,
                        1.0,
                    ),
                    width: 720,
                    height: 540,
                    depth_scale: 0.1,
                }
            }
            SynthStyle::Ycbv => Camera {
                k: Matrix3::new(
                    1066.778, 0.0, 312.9869, 0.0, 1067.487, 241.3109, 0.0, 0.0, 1.0,
                ),
                width: 640,
                height: 480,
                depth_scale: 0.1,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn styles_follow_the_catalogue() {
        for style in SynthStyle::ALL {
            let params = style.kind().params();
            assert_eq!(SynthStyle::parse(style.name()).unwrap(), style);
            let camera = style.camera(3);
            assert_eq!(Some((camera.width, camera.height)), params.image_size);
            for id in style.object_ids() {
                assert!(params.object_ids.contains(id), "{style:?} {id}");
            }
            for id in style.test_scene_ids() {
                assert!(params.test_scene_ids.contains(id), "{style:?} {id}");
            }
        }
        assert_eq!(
            SynthStyle::Tless.kind().params().test_split,
            "test_primesense"
        );
        assert!(SynthStyle::parse("hb").is_err());
        assert_ne!(SynthStyle::Tless.camera(0).k, SynthStyle::Tless.camera(1).k);
        let shown = super::super::synthetic_objects();
        assert!(SynthStyle::Linemod.unseen_objects(&shown).is_empty());
        let mut shown = shown;
        for (o, id) in shown.iter_mut().zip(SynthStyle::Ycbv.object_ids()) {
            o.id = id;
        }
        let unseen = SynthStyle::Ycbv.unseen_objects(&shown);
        assert_eq!(unseen.len(), 21 - 6);
        assert!(
            unseen
                .iter()
                .all(|o| !SynthStyle::Ycbv.object_ids().contains(&o.id))
        );
    }
}
