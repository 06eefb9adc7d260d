//! Grid path planning: 8-connected A* with the octile heuristic on a blocked/free grid, and
//! the reachable set. Diagonal moves may not cut the corner of a blocked cell.

use crate::grid::{Cell2, Grid, NEIGHBOURS8};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

fn moves(g: &Grid<bool, 2>, c: Cell2) -> impl Iterator<Item = (Cell2, f32)> + '_ {
    let [nx, ny] = g.spec.shape.map(|v| v as i64);
    NEIGHBOURS8.iter().filter_map(move |&(di, dj)| {
        let (a, b) = (c[0] as i64 + di, c[1] as i64 + dj);
        if a < 0 || b < 0 || a >= nx || b >= ny {
            return None;
        }
        let n = [a as usize, b as usize];
        if *g.get(n) {
            return None;
        }
        if di != 0 && dj != 0 && (*g.get([a as usize, c[1]]) || *g.get([c[0], b as usize])) {
            return None;
        }
        Some((n, if di != 0 && dj != 0 { std::f32::consts::SQRT_2 } else { 1.0 }))
    })
}

fn octile(a: Cell2, b: Cell2) -> f32 {
    let dx = (a[0] as f32 - b[0] as f32).abs();
    let dy = (a[1] as f32 - b[1] as f32).abs();
    dx.max(dy) + (std::f32::consts::SQRT_2 - 1.0) * dx.min(dy)
}

/// Shortest 8-connected path from `start` to `goal` over free cells (`blocked` false), both
/// ends included; `None` if unreachable. Ties broken by cell index, so it is deterministic.
pub fn astar(blocked: &Grid<bool, 2>, start: Cell2, goal: Cell2) -> Option<Vec<Cell2>> {
    if *blocked.get(start) || *blocked.get(goal) {
        return None;
    }
    let spec = blocked.spec;
    let mut g = vec![f32::INFINITY; spec.len()];
    let mut parent = vec![u32::MAX; spec.len()];
    let mut open = BinaryHeap::new();
    let si = spec.linear(start);
    g[si] = 0.0;
    // Keys as ordered integers (cost · 1e4) keep the heap total-ordered and deterministic.
    let key = |f: f32| (f * 1e4) as u64;
    open.push(Reverse((key(octile(start, goal)), si)));
    let gi = spec.linear(goal);
    while let Some(Reverse((_, i))) = open.pop() {
        if i == gi {
            let mut path = vec![goal];
            let mut k = i;
            while k != si {
                k = parent[k] as usize;
                path.push(spec.unlinear(k));
            }
            path.reverse();
            return Some(path);
        }
        let c = spec.unlinear(i);
        for (n, cost) in moves(blocked, c) {
            let ni = spec.linear(n);
            let ng = g[i] + cost;
            if ng < g[ni] - 1e-6 {
                g[ni] = ng;
                parent[ni] = i as u32;
                open.push(Reverse((key(ng + octile(n, goal)), ni)));
            }
        }
    }
    None
}

/// Cells reachable from `start` through free cells (8-connected, no corner cutting).
pub fn reachable(blocked: &Grid<bool, 2>, start: Cell2) -> Grid<bool, 2> {
    let spec = blocked.spec;
    let mut seen = Grid::filled(spec, false);
    if *blocked.get(start) {
        return seen;
    }
    let mut queue = std::collections::VecDeque::from([start]);
    *seen.get_mut(start) = true;
    while let Some(c) = queue.pop_front() {
        for (n, _) in moves(blocked, c) {
            if !*seen.get(n) {
                *seen.get_mut(n) = true;
                queue.push_back(n);
            }
        }
    }
    seen
}
