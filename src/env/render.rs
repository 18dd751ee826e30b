//! Offscreen pictures of the MuJoCo environments (`dac record`,
//! docs/ALGORITHM.md section 13): MuJoCo's own renderer on an OpenGL
//! context made headless through EGL (Mesa's software rasteriser on a
//! machine without a GPU).
//!
//! The camera of each task is Gymnasium's (`default_camera_config` on a
//! free camera; what is not configured is Gymnasium's `_init_camera`: the
//! point looked at is the median of the geoms' positions in the first
//! frame, the distance the model's extent, azimuth 90 and elevation -45 are
//! MuJoCo's defaults). One change, for the tasks that move away from where
//! they start (hopper, walker2d, halfcheetah): the point looked at moves
//! with the tracked body's centre of mass in the ground plane,
//!
//! ```text
//! lookat(t) = lookat(0) + (com_xy(t) - com_xy(0), 0)
//! ```
//!
//! so the first frame of an episode is Gymnasium's and the body stays in
//! view (Gymnasium 1.4 renders these tasks with a fixed free camera, whose
//! `trackbodyid` MuJoCo ignores, and a hopper leaves the picture after a
//! metre). AntMaze is seen from straight above the maze's centre with the
//! goal drawn as a red ball.

use anyhow::{Result, anyhow, bail};

use crate::task::Task;
use crate::task::maze::{AntMazeSpec, CELL};
use mujoco_rs::prelude::{MjData, MjModel, MjtGeom, MjvCamera};
use mujoco_rs::renderer::MjRenderer;
use mujoco_rs::wrappers::mj_model::traits::ModelType;

/// Where the camera looks from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The point looked at in the first frame; `None` = the median of the
    /// geoms' positions, per axis (Gymnasium's default).
    pub lookat: Option<[f64; 3]>,
    /// Distance from that point; `None` = the model's extent.
    pub distance: Option<f64>,
    /// Azimuth in degrees (90 = looking along +y).
    pub azimuth: f64,
    /// Elevation in degrees (negative = from above).
    pub elevation: f64,
    /// Body whose centre of mass the point looked at follows in x and y;
    /// `None` = a fixed camera.
    pub follow: Option<usize>,
    /// Leave the model's sites out of the picture (the gym mazes' `target`
    /// site, which the markers replace).
    pub hide_sites: bool,
}

impl Default for View {
    /// Gymnasium's free camera before its task's configuration.
    fn default() -> View {
        View {
            lookat: None,
            distance: None,
            azimuth: 90.0,
            elevation: -45.0,
            follow: None,
            hide_sites: false,
        }
    }
}

impl View {
    /// Gymnasium's camera of a locomotion task (hopper and walker2d:
    /// `trackbodyid` 2, lookat (0, 0, 1.15), elevation -20, distance 3 and
    /// 4; halfcheetah: distance 4), following body 2 (halfcheetah: its
    /// torso, body 1).
    pub fn locomotion(task: Task) -> View {
        let legged = |distance| View {
            lookat: Some([0.0, 0.0, 1.15]),
            distance: Some(distance),
            elevation: -20.0,
            follow: Some(2),
            ..View::default()
        };
        match task {
            Task::Hopper => legged(3.0),
            Task::Walker2d => legged(4.0),
            _ => View {
                distance: Some(4.0),
                follow: Some(1),
                ..View::default()
            },
        }
    }

    /// gymnasium-robotics' `AdroitHandPen-v1` camera: distance 1, azimuth
    /// -45.
    pub fn pen() -> View {
        View {
            distance: Some(1.0),
            azimuth: -45.0,
            ..View::default()
        }
    }

    /// gymnasium-robotics' `FrankaKitchen-v1` camera: lookat (-0.2, 0.5,
    /// 2.0), distance 2.2, azimuth 70, elevation -35.
    pub fn kitchen() -> View {
        View {
            lookat: Some([-0.2, 0.5, 2.0]),
            distance: Some(2.2),
            azimuth: 70.0,
            elevation: -35.0,
            ..View::default()
        }
    }

    /// Straight down on the centre of `spec`'s maze, from high enough that
    /// the whole map fits MuJoCo's 45 degree field of view with a margin
    /// (+x to the right, +y up); the model's sites hidden (the gym
    /// flavour's `target` site stays where the model put it, gymnasium-
    /// robotics moves it to the goal: [`maze_goal_marker`] is that ball).
    pub fn maze_from_above(spec: &AntMazeSpec) -> View {
        let (rows, cols) = spec.map.shape();
        let a = spec.cell_centre((0, 0));
        let b = spec.cell_centre((rows.saturating_sub(1), cols.saturating_sub(1)));
        let span = rows.max(cols) as f64 * CELL;
        View {
            lookat: Some([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.0]),
            distance: Some(1.08 * 0.5 * span / (22.5f64).to_radians().tan()),
            azimuth: 90.0,
            elevation: -90.0,
            follow: None,
            hide_sites: true,
        }
    }
}

/// gymnasium-robotics' goal ball of the mazes: radius `0.2 * CELL`,
/// centred half a wall height (`0.5 * CELL / 2`) up, red at alpha 0.7.
pub fn maze_goal_marker(goal: [f64; 2]) -> Marker {
    Marker {
        pos: [goal[0], goal[1], 0.25 * CELL],
        radius: 0.2 * CELL,
        rgba: [1.0, 0.0, 0.0, 0.7],
    }
}

/// A marker drawn into the scene (not part of the model): a ball.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Marker {
    /// Centre.
    pub pos: [f64; 3],
    /// Radius.
    pub radius: f64,
    /// Colour, RGBA in [0, 1].
    pub rgba: [f32; 4],
}

/// A picture size and, once the first frame is drawn, MuJoCo's renderer.
/// One canvas draws one environment's episodes: call [`Canvas::new_episode`]
/// before each, so the camera starts again from the episode's first state.
pub struct Canvas {
    width: u32,
    height: u32,
    shadows: bool,
    renderer: Option<MjRenderer>,
    /// The first frame's point looked at and the followed body's (x, y).
    origin: Option<([f64; 3], [f64; 2])>,
}

impl std::fmt::Debug for Canvas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Canvas")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("shadows", &self.shadows)
            .field("started", &self.renderer.is_some())
            .finish()
    }
}

/// The message when no OpenGL context can be made.
pub const NO_RENDERER_HINT: &str = "no offscreen OpenGL renderer: EGL could not make a context \
     (Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri provide one; scripts/setup.sh installs them)";

impl Canvas {
    /// A `width` x `height` canvas (pixels, both at least 1 and at most
    /// 4096). The renderer starts at the first [`Canvas::draw`].
    pub fn new(width: u32, height: u32) -> Result<Canvas> {
        if !(1..=4096).contains(&width) || !(1..=4096).contains(&height) {
            bail!("a picture of {width}x{height} pixels: both sides must be in 1..=4096");
        }
        Ok(Canvas {
            width,
            height,
            shadows: true,
            renderer: None,
            origin: None,
        })
    }

    /// The same canvas drawing no shadows: 3-6 times faster on a software
    /// renderer (the shadow map is MuJoCo's 4096 x 4096 per light), but no
    /// longer Gymnasium's picture. Before the first draw only.
    pub fn without_shadows(mut self) -> Canvas {
        self.shadows = false;
        self
    }

    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The next frame starts an episode: the camera is placed again.
    pub fn new_episode(&mut self) {
        self.origin = None;
    }

    /// Makes the OpenGL context and MuJoCo's renderer for `model` now
    /// (the first [`Canvas::draw`] does otherwise): fails with
    /// [`NO_RENDERER_HINT`] where there is no EGL.
    pub fn start(&mut self, model: &MjModel) -> Result<()> {
        if self.renderer.is_some() {
            return Ok(());
        }
        // The offscreen buffer is sized from the model (Gymnasium sets it
        // to the picture size the same way), so a copy carries the size.
        let mut sized = model.clone();
        let global = &mut sized.vis_mut().global;
        global.offwidth = global.offwidth.max(self.width as i32);
        global.offheight = global.offheight.max(self.height as i32);
        if !self.shadows {
            // No shadow map: MuJoCo then draws no shadows.
            sized.vis_mut().quality.shadowsize = 0;
        }
        let renderer = MjRenderer::builder()
            .width(self.width)
            .height(self.height)
            .num_visual_user_geom(4)
            .build(&sized)
            .map_err(|e| match e {
                mujoco_rs::prelude::RendererError::GlutinError(g) => {
                    anyhow!("{NO_RENDERER_HINT} ({g})")
                }
                other => anyhow!("MuJoCo's renderer: {other}"),
            })?;
        self.renderer = Some(renderer);
        Ok(())
    }

    /// Draws `data`'s state seen from `view` with `markers`, and returns
    /// the picture: `height` rows of `width` RGB pixels, top row first.
    pub fn draw<M: ModelType>(
        &mut self,
        data: &mut MjData<M>,
        view: &View,
        markers: &[Marker],
    ) -> Result<&[u8]> {
        self.start(data.model())?;
        let origin = *self.origin.get_or_insert_with(|| {
            let lookat = view.lookat.unwrap_or_else(|| median_geom_position(data));
            (lookat, followed_xy(data, view.follow))
        });
        let renderer = self.renderer.as_mut().expect("started above");
        let mut cam = MjvCamera::default();
        let now = followed_xy(data, view.follow);
        cam.lookat = [
            origin.0[0] + now[0] - origin.1[0],
            origin.0[1] + now[1] - origin.1[1],
            origin.0[2],
        ];
        cam.distance = view.distance.unwrap_or_else(|| data.model().stat().extent);
        cam.azimuth = view.azimuth;
        cam.elevation = view.elevation;
        renderer.set_camera(cam);
        let mut opts = renderer.opts().clone();
        let shown = u8::from(!view.hide_sites);
        if opts.sitegroup[..3].iter().any(|&g| g != shown) {
            // MuJoCo shows site groups 0-2 by default.
            opts.sitegroup[..3].fill(shown);
            renderer.set_opts(opts);
        }
        renderer
            .sync_data(data)
            .map_err(|e| anyhow!("MuJoCo's renderer: {e}"))?;
        let scene = renderer.user_scene_mut();
        scene.clear_geom();
        for m in markers {
            // SAFETY: the user scene was made with room for 4 geoms and
            // `try_create_geom` checks the count; the new geom belongs to
            // no model element (the index contract concerns model ids).
            unsafe {
                scene.try_create_geom(
                    MjtGeom::mjGEOM_SPHERE,
                    Some([m.radius, m.radius, m.radius]),
                    Some(m.pos),
                    None,
                    Some(m.rgba),
                )
            }
            .map_err(|e| anyhow!("drawing a marker: {e}"))?;
        }
        renderer
            .render()
            .map_err(|e| anyhow!("MuJoCo's renderer: {e}"))?;
        renderer
            .rgb_flat()
            .ok_or_else(|| anyhow!("MuJoCo's renderer gave no RGB picture"))
    }
}

/// The median of the geoms' positions, per axis (numpy's median: the mean
/// of the two middle values for an even count).
fn median_geom_position<M: ModelType>(data: &MjData<M>) -> [f64; 3] {
    let xpos = data.geom_xpos();
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut v: Vec<f64> = xpos.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        *o = match n {
            0 => 0.0,
            _ if n % 2 == 1 => v[n / 2],
            _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        };
    }
    out
}

/// The followed body's centre of mass in the ground plane (0 when the
/// camera follows nothing).
fn followed_xy<M: ModelType>(data: &MjData<M>, follow: Option<usize>) -> [f64; 2] {
    match follow {
        Some(b) => {
            let c = data.subtree_com()[b];
            [c[0], c[1]]
        }
        None => [0.0, 0.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_checked() {
        assert!(Canvas::new(0, 10).is_err());
        assert!(Canvas::new(10, 5000).is_err());
        assert_eq!(Canvas::new(480, 320).unwrap().size(), (480, 320));
    }
}
