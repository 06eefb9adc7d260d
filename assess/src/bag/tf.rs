//! A transform tree from a bag's `/tf` and `/tf_static` (SPEC §12.6): each child frame's pose in
//! its parent over time, and the pose of a frame in an ancestor frame at a time, composed along
//! the chain with each dynamic link interpolated as poses are (§12.1).

use super::wire::Transform;
use crate::trajectory::{Pose, Trajectory};
use std::collections::BTreeMap;

#[derive(Default)]
struct Link {
    parent: String,
    fixed: Option<Pose>,
    stamped: Vec<(f64, Pose)>,
    path: Option<Trajectory>,
}

/// The frames and their links.
#[derive(Default)]
pub struct TfTree {
    links: BTreeMap<String, Link>,
}

impl TfTree {
    /// Add a transform; `fixed` for `/tf_static` (valid at every time).
    pub fn add(&mut self, t: Transform, fixed: bool) {
        let link = self.links.entry(t.child).or_default();
        link.parent = t.header.frame_id;
        if fixed {
            link.fixed = Some(t.pose);
        } else {
            link.stamped.push((t.header.stamp, t.pose));
        }
    }

    /// Sort every dynamic link by time (of transforms with one stamp, the first is kept, as of
    /// poses on a pose topic).
    pub fn finish(&mut self) {
        for link in self.links.values_mut() {
            link.path = Trajectory::from_stamped(std::mem::take(&mut link.stamped));
        }
    }

    /// The frames that have a parent, sorted.
    pub fn frames(&self) -> Vec<&str> {
        self.links.keys().map(String::as_str).collect()
    }

    /// The pose of `frame` in `target` at time `t` (each dynamic link within `max_gap` seconds
    /// of a transform), `Ok(None)` where a link has no transform near `t`, an error where
    /// `target` is not an ancestor of `frame`.
    pub fn pose(&self, target: &str, frame: &str, t: f64, max_gap: f64) -> Result<Option<Pose>, String> {
        let mut pose = Pose::IDENTITY;
        let mut node = frame;
        let mut hops = 0;
        while node != target {
            let Some(link) = self.links.get(node) else {
                return Err(format!(
                    "no transform chain from `{frame}` to `{target}` in /tf and /tf_static (it stops at `{node}`; frames with a parent: {})",
                    self.frames().join(", ")
                ));
            };
            hops += 1;
            if hops > self.links.len() {
                return Err(format!("the transforms from `{frame}` form a loop"));
            }
            let step = match (&link.fixed, &link.path) {
                (Some(p), _) => *p,
                (None, Some(path)) => match path.at(t, max_gap) {
                    Some(p) => p,
                    None => return Ok(None),
                },
                (None, None) => return Ok(None),
            };
            pose = step.compose(&pose);
            node = &link.parent;
        }
        Ok(Some(pose))
    }
}
