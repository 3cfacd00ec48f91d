//! Animated jumps (`actor eval --gif`): the robot's colliders ([`Sim::solids`], the robot
//! description's boxes, cylinders and spheres) drawn from a three-quarter view with flat
//! shading and shadows on a gridded ground, rasterized by tiny-skia and encoded as a GIF.
//!
//! [`Sim::solids`]: crate::sim::world::Sim::solids

use std::f32::consts::TAU;
use std::path::Path;

use anyhow::Context;
use rapier3d::math::Vector;
use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, PixmapPaint, Stroke, Transform};

use crate::config::Config;
use crate::sim::world::{Moment, Solid, SolidShape};
use tgpo_proto::spaces::Phase;

type V3 = [f32; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V3) -> V3 {
    let n = dot(a, a).sqrt().max(1e-9);
    [a[0] / n, a[1] / n, a[2] / n]
}
fn v3(v: Vector) -> V3 {
    [v.x, v.y, v.z]
}

/// Image size, px, and scale, px per m.
const W: u32 = 560;
const H: u32 = 350;
const SCALE: f32 = 230.0;
/// Control steps per GIF frame, and each frame's delay in 1/100 s (10 ms steps: 0.75× speed).
const STEPS_PER_FRAME: usize = 3;
const DELAY_CS: u16 = 4;
/// The camera's direction from the scene (front right, above) and the light's.
const TO_CAMERA: V3 = [0.55, -1.0, 0.45];
const TO_LIGHT: V3 = [0.35, -0.45, 0.82];

const SKY: [u8; 3] = [236, 240, 245];
const GROUND: [u8; 3] = [214, 206, 190];
const GRID: [u8; 3] = [190, 181, 164];
const TRUNK: [u8; 3] = [70, 86, 110];
const LEG: [u8; 3] = [120, 130, 145];
const FOOT: [u8; 3] = [40, 40, 44];
const TARGET: [u8; 3] = [200, 60, 50];
const TAKE_OFF: [u8; 3] = [60, 110, 200];
const FLIGHT_LANDING: [u8; 3] = [230, 140, 40];

struct View {
    target: V3,
    right: V3,
    up: V3,
    fwd: V3,
}

impl View {
    fn new(target: V3) -> Self {
        let c = norm(TO_CAMERA);
        let fwd = [-c[0], -c[1], -c[2]];
        let right = norm(cross(fwd, [0.0, 0.0, 1.0]));
        let up = cross(right, fwd);
        Self { target, right, up, fwd }
    }

    fn project(&self, p: V3) -> (f32, f32) {
        let d = sub(p, self.target);
        (W as f32 / 2.0 + SCALE * dot(d, self.right), H as f32 / 2.0 - SCALE * dot(d, self.up))
    }

    /// Distance along the view direction: larger is farther.
    fn depth(&self, p: V3) -> f32 {
        dot(sub(p, self.target), self.fwd)
    }
}

/// A convex planar face in world coordinates with its outward normal.
struct Face {
    pts: Vec<V3>,
    normal: V3,
    color: [u8; 3],
}

fn color_of(s: &Solid) -> [u8; 3] {
    if s.trunk {
        TRUNK
    } else if s.foot {
        FOOT
    } else {
        LEG
    }
}

/// The faces of a box or a cylinder (14-sided prism); a ball has none (drawn as a disc).
fn faces(s: &Solid) -> Vec<Face> {
    let color = color_of(s);
    let at = |p: V3| v3(s.pose.transform_point(Vector::new(p[0], p[1], p[2])));
    let dir = |n: V3| v3(s.pose.rotation * Vector::new(n[0], n[1], n[2]));
    match s.shape {
        SolidShape::Cuboid { half } => {
            let mut out = Vec::with_capacity(6);
            for axis in 0..3 {
                for sign in [-1.0f32, 1.0] {
                    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                    let corner = |su: f32, sv: f32| {
                        let mut p = [0.0; 3];
                        p[axis] = sign * half[axis];
                        p[u] = su * half[u];
                        p[v] = sv * half[v];
                        at(p)
                    };
                    let mut n = [0.0; 3];
                    n[axis] = sign;
                    let pts =
                        vec![corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)];
                    out.push(Face { pts, normal: dir(n), color });
                }
            }
            out
        }
        SolidShape::Cylinder { half_height, radius } => {
            const SIDES: usize = 14;
            let ring = |y: f32| -> Vec<V3> {
                (0..SIDES)
                    .map(|k| {
                        let t = k as f32 * TAU / SIDES as f32;
                        at([radius * t.cos(), y, radius * t.sin()])
                    })
                    .collect()
            };
            let (bottom, top) = (ring(-half_height), ring(half_height));
            let mut out = Vec::with_capacity(SIDES + 2);
            for k in 0..SIDES {
                let k1 = (k + 1) % SIDES;
                let t = (k as f32 + 0.5) * TAU / SIDES as f32;
                let pts = vec![bottom[k], bottom[k1], top[k1], top[k]];
                out.push(Face { pts, normal: dir([t.cos(), 0.0, t.sin()]), color });
            }
            out.push(Face { pts: top, normal: dir([0.0, 1.0, 0.0]), color });
            out.push(Face { pts: bottom, normal: dir([0.0, -1.0, 0.0]), color });
            out
        }
        SolidShape::Ball { .. } => Vec::new(),
    }
}

fn paint(rgb: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(rgb[0], rgb[1], rgb[2], alpha);
    p.anti_alias = true;
    p
}

fn shade(rgb: [u8; 3], light: f32) -> [u8; 3] {
    rgb.map(|c| (c as f32 * light).clamp(0.0, 255.0) as u8)
}

fn polygon(pts: &[(f32, f32)]) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    pb.move_to(pts.first()?.0, pts.first()?.1);
    for p in &pts[1..] {
        pb.line_to(p.0, p.1);
    }
    pb.close();
    pb.finish()
}

fn fill(px: &mut Pixmap, pts: &[(f32, f32)], rgb: [u8; 3], alpha: u8) {
    if let Some(path) = polygon(pts) {
        px.fill_path(&path, &paint(rgb, alpha), FillRule::Winding, Transform::identity(), None);
    }
}

fn line(px: &mut Pixmap, a: (f32, f32), b: (f32, f32), rgb: [u8; 3], width: f32) {
    let mut pb = PathBuilder::new();
    pb.move_to(a.0, a.1);
    pb.line_to(b.0, b.1);
    if let Some(path) = pb.finish() {
        let stroke = Stroke { width, ..Stroke::default() };
        px.stroke_path(&path, &paint(rgb, 255), &stroke, Transform::identity(), None);
    }
}

fn disc(px: &mut Pixmap, c: (f32, f32), r: f32, rgb: [u8; 3], alpha: u8) {
    if let Some(path) = PathBuilder::from_circle(c.0, c.1, r) {
        px.fill_path(&path, &paint(rgb, alpha), FillRule::Winding, Transform::identity(), None);
    }
}

/// Where a point's shadow falls on the ground (along the light).
fn on_ground(p: V3, l: V3) -> V3 {
    let t = p[2] / l[2];
    [p[0] - l[0] * t, p[1] - l[1] * t, 0.0]
}

/// What the animation marks on the ground: the start and the target line, x in m.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Marks {
    pub(crate) start_x: f32,
    pub(crate) target_x: f32,
}

/// One frame: the ground, the shadows, the trunk's path so far (`trail`), the robot, and the
/// timeline at `progress` (0..1) through the episode.
fn draw(m: &Moment, view: &View, marks: Marks, trail: &[V3], progress: f32) -> anyhow::Result<Pixmap> {
    let mut px = Pixmap::new(W, H).context("image size")?;
    px.fill(tiny_skia::Color::from_rgba8(SKY[0], SKY[1], SKY[2], 255));
    draw_ground(&mut px, view, marks);
    let l = norm(TO_LIGHT);
    draw_shadows(&mut px, m, view, l)?;
    // The trunk's path so far.
    for w in trail.windows(2) {
        line(&mut px, view.project(w[0]), view.project(w[1]), [90, 120, 170], 1.2);
    }
    draw_solids(&mut px, m, view, l);
    draw_timeline(&mut px, m.phase, progress);
    Ok(px)
}

/// The ground: a patch around the jump with a 0.1 m grid, the start and the target.
fn draw_ground(px: &mut Pixmap, view: &View, marks: Marks) {
    let (x0, x1) = (marks.start_x - 0.8, marks.target_x + 0.9);
    let (y0, y1) = (-0.6f32, 0.6f32);
    let g = |x: f32, y: f32| view.project([x, y, 0.0]);
    fill(px, &[g(x0, y0), g(x1, y0), g(x1, y1), g(x0, y1)], GROUND, 255);
    let mut x = (x0 * 10.0).ceil() / 10.0;
    while x <= x1 {
        line(px, g(x, y0), g(x, y1), GRID, 0.7);
        x += 0.1;
    }
    let mut y = y0;
    while y <= y1 + 1e-4 {
        line(px, g(x0, y), g(x1, y), GRID, 0.7);
        y += 0.1;
    }
    line(px, g(marks.start_x, y0), g(marks.start_x, y1), [120, 120, 120], 1.5);
    line(px, g(marks.target_x, y0), g(marks.target_x, y1), TARGET, 2.0);
}

/// Shadows along the light `l`, one layer so that overlaps do not darken twice.
fn draw_shadows(px: &mut Pixmap, m: &Moment, view: &View, l: V3) -> anyhow::Result<()> {
    let mut shadow = Pixmap::new(W, H).context("image size")?;
    for s in &m.solids {
        for f in faces(s) {
            let pts: Vec<(f32, f32)> = f.pts.iter().map(|p| view.project(on_ground(*p, l))).collect();
            fill(&mut shadow, &pts, [0, 0, 0], 255);
        }
        if let SolidShape::Ball { radius } = s.shape {
            disc(
                &mut shadow,
                view.project(on_ground(v3(s.pose.translation), l)),
                radius * SCALE,
                [0, 0, 0],
                255,
            );
        }
    }
    px.draw_pixmap(
        0,
        0,
        shadow.as_ref(),
        &PixmapPaint { opacity: 0.28, ..PixmapPaint::default() },
        Transform::identity(),
        None,
    );
    Ok(())
}

/// Faces that look at the camera and the balls, far to near, lit by the light `l`.
fn draw_solids(px: &mut Pixmap, m: &Moment, view: &View, l: V3) {
    enum Item {
        Face(Face),
        Ball(V3, f32, [u8; 3]),
    }
    let to_cam = norm(TO_CAMERA);
    let mut items: Vec<(f32, Item)> = Vec::new();
    for s in &m.solids {
        if let SolidShape::Ball { radius } = s.shape {
            let c = v3(s.pose.translation);
            items.push((view.depth(c), Item::Ball(c, radius, color_of(s))));
        }
        for f in faces(s).into_iter().filter(|f| dot(f.normal, to_cam) > 0.0) {
            let n = f.pts.len() as f32;
            let c = f.pts.iter().fold([0.0; 3], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]);
            items.push((view.depth(c), Item::Face(f)));
        }
    }
    items.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (_, item) in items {
        match item {
            Item::Face(f) => {
                let light = 0.38 + 0.62 * dot(f.normal, l).max(0.0);
                let pts: Vec<(f32, f32)> = f.pts.iter().map(|p| view.project(*p)).collect();
                fill(px, &pts, shade(f.color, light), 255);
                if let Some(path) = polygon(&pts) {
                    let stroke = Stroke { width: 0.6, ..Stroke::default() };
                    px.stroke_path(
                        &path,
                        &paint(shade(f.color, 0.6), 255),
                        &stroke,
                        Transform::identity(),
                        None,
                    );
                }
            }
            Item::Ball(c, r, rgb) => {
                let p = view.project(c);
                disc(px, p, r * SCALE, rgb, 255);
                disc(
                    px,
                    (p.0 - 0.3 * r * SCALE, p.1 - 0.3 * r * SCALE),
                    0.4 * r * SCALE,
                    shade(rgb, 2.2),
                    200,
                );
            }
        }
    }
}

/// The timeline: how far through the episode, coloured by the acting phase.
fn draw_timeline(px: &mut Pixmap, phase: Option<Phase>, progress: f32) {
    let (bx, by, bw, bh) = (20.0, H as f32 - 14.0, W as f32 - 40.0, 6.0);
    fill(px, &[(bx, by), (bx + bw, by), (bx + bw, by + bh), (bx, by + bh)], [205, 208, 214], 255);
    let phase_rgb = match phase {
        Some(Phase::TakeOff) => TAKE_OFF,
        Some(Phase::FlightLanding) => FLIGHT_LANDING,
        None => [120, 120, 120],
    };
    let fw = bw * progress.clamp(0.0, 1.0);
    fill(px, &[(bx, by), (bx + fw, by), (bx + fw, by + bh), (bx, by + bh)], phase_rgb, 255);
}

/// The camera looks at the middle of the trunk's path, 0.45 m up.
fn view_for(moments: &[Moment]) -> View {
    let xs: Vec<f32> = moments
        .iter()
        .filter_map(|m| m.solids.iter().find(|s| s.trunk).map(|s| s.pose.translation.x))
        .collect();
    let (lo, hi) = xs.iter().fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
    let mid = if xs.is_empty() { 0.0 } else { 0.5 * (lo + hi) };
    View::new([mid, 0.0, 0.45])
}

/// Writes the jump as `gif` (every second control step, looping) and its highest moment as
/// `png`.
/// `actor eval --gif`: the first test jump drawn as `jump.gif` and `jump.png` in `out`, with
/// its start and target marked.
pub fn write_gif(moments: &[Moment], cfg: &Config, out: &Path) -> anyhow::Result<()> {
    let start_x =
        moments.first().and_then(|m| m.solids.iter().find(|s| s.trunk)).map_or(0.0, |s| s.pose.translation.x);
    let marks = Marks { start_x, target_x: start_x + cfg.task.x_d };
    write_jump(moments, marks, &out.join("jump.gif"), &out.join("jump.png"))
}

pub(crate) fn write_jump(
    moments: &[Moment],
    marks: Marks,
    gif_path: &Path,
    png_path: &Path,
) -> anyhow::Result<()> {
    anyhow::ensure!(!moments.is_empty(), "no moments to draw");
    let view = view_for(moments);
    let trunk = |m: &Moment| m.solids.iter().find(|s| s.trunk).map(|s| v3(s.pose.translation));
    let trail: Vec<V3> = moments.iter().filter_map(trunk).collect();
    let file = std::fs::File::create(gif_path).with_context(|| format!("creating {}", gif_path.display()))?;
    let mut enc = gif::Encoder::new(std::io::BufWriter::new(file), W as u16, H as u16, &[])?;
    enc.set_repeat(gif::Repeat::Infinite)?;
    let n = moments.len();
    // Moment i with the trunk's path up to it.
    let draw_at = |i: usize| {
        draw(&moments[i], &view, marks, &trail[..trail.len().min(i + 1)], i as f32 / (n - 1).max(1) as f32)
    };
    let picked: Vec<usize> = (0..n).step_by(STEPS_PER_FRAME).chain(std::iter::once(n - 1)).collect();
    for (k, &i) in picked.iter().enumerate() {
        if k > 0 && picked[k - 1] == i {
            continue;
        }
        let px = draw_at(i)?;
        let mut rgba = px.data().to_vec();
        let mut frame = gif::Frame::from_rgba_speed(W as u16, H as u16, &mut rgba, 10);
        frame.delay = if i == n - 1 { 150 } else { DELAY_CS };
        enc.write_frame(&frame)?;
    }
    let highest = (0..n)
        .max_by(|a, b| {
            let z = |i: usize| trunk(&moments[i]).map_or(0.0, |p| p[2]);
            z(*a).total_cmp(&z(*b))
        })
        .unwrap_or(0);
    let px = draw_at(highest)?;
    px.save_png(png_path).with_context(|| format!("writing {}", png_path.display()))?;
    Ok(())
}

/// The moments as JSON for the dashboard's player (`learner` web page, `actor view`): the
/// solids once (`shape` box/cylinder/ball with its sizes, `part` trunk/leg/foot), then per
/// moment the phase and each solid's pose `[x, y, z, qx, qy, qz, qw]`.
pub(crate) fn moments_json(moments: &[Moment], control_dt: f32) -> serde_json::Value {
    use serde_json::json;
    let solids: Vec<serde_json::Value> = moments
        .first()
        .map(|m| {
            m.solids
                .iter()
                .map(|s| {
                    let part = if s.trunk {
                        "trunk"
                    } else if s.foot {
                        "foot"
                    } else {
                        "leg"
                    };
                    match s.shape {
                        SolidShape::Cuboid { half } => json!({"shape": "box", "half": half, "part": part}),
                        SolidShape::Cylinder { half_height, radius } => {
                            json!({"shape": "cylinder", "half_height": half_height, "radius": radius, "part": part})
                        }
                        SolidShape::Ball { radius } => json!({"shape": "ball", "radius": radius, "part": part}),
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    let frames: Vec<serde_json::Value> = moments
        .iter()
        .map(|m| {
            let poses: Vec<[f32; 7]> = m
                .solids
                .iter()
                .map(|s| {
                    let (t, q) = (s.pose.translation, s.pose.rotation.to_array());
                    [t.x, t.y, t.z, q[0], q[1], q[2], q[3]]
                })
                .collect();
            json!({"phase": m.phase.map(|p| p.name()), "poses": poses})
        })
        .collect();
    json!({"dt": control_dt, "solids": solids, "frames": frames})
}

/// One mean-action test jump of `policies` from `seed`, as the player's JSON
/// ([`moments_json`] with the jump's figures and the target).
pub(crate) fn jump_json(
    policies: &tgpo_proto::policy::PolicySet,
    cfg: &Config,
    seed: u64,
) -> anyhow::Result<serde_json::Value> {
    let (report, rec) = crate::tools::eval::evaluate(policies, cfg, 1, seed)?;
    let mut v = moments_json(&rec.moments, cfg.sim.control_dt);
    let j = report.jumps.first();
    v["seed"] = seed.into();
    v["version"] = policies.version.into();
    v["jump"] = serde_json::json!({
        "displacement_m": j.map(|j| j.displacement_m), "height_m": j.map(|j| j.height_m),
        "success": j.map(|j| j.success), "failure": j.and_then(|j| j.failure.clone()),
    });
    // The jump's own target: drawn from the ranges when the policy is target-conditioned.
    v["target"] = serde_json::json!(j.map_or([cfg.task.x_d, cfg.task.z_d], |j| j.target));
    Ok(v)
}
