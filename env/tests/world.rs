//! Worlds: placement rules, reproducibility, assets, ground truth (SPEC §1).

use sylva_env::config::{self, preset_names};
use sylva_env::grid::GridSpec;
use sylva_env::world::{AssetKind, World, WorldConfig};

fn world(name: &str, seed: Option<u64>) -> World {
    let (c, _) = config::load::<WorldConfig>("worlds", name).unwrap();
    World::build(&c, seed).unwrap()
}

#[test]
fn all_thesis_presets_exist_and_parse() {
    let names = preset_names("worlds");
    for asset in ["rect", "cross", "helicoid", "tree"] {
        for sp in ["sparse", "dense"] {
            for d in 1..=3 {
                let n = format!("{asset}-{sp}-{d}");
                assert!(names.contains(&n.as_str()), "{n}");
                let (c, _) = config::load::<WorldConfig>("worlds", &n).unwrap();
                assert_eq!(c.n_assets, if sp == "sparse" { 25 } else { 50 });
                assert_eq!(c.distribution, d);
            }
        }
        assert!(names.contains(&format!("{asset}-single").as_str()));
    }
}

#[test]
fn placement_rules_hold_and_the_seed_reproduces() {
    for name in ["rect-dense-1", "tree-sparse-2", "cross-dense-3"] {
        let w = world(name, None);
        let c = &w.config;
        assert_eq!(w.assets.len(), c.n_assets);
        let lim = c.size / 2.0 - c.edge_margin;
        for (i, a) in w.assets.iter().enumerate() {
            let p = a.placement;
            assert!(p.x.abs() <= lim && p.y.abs() <= lim);
            assert!((p.x - c.start[0]).hypot(p.y - c.start[1]) >= c.start_clearance);
            assert!((0.7..=1.3).contains(&p.scale_xy) && (0.7..=1.3).contains(&p.scale_z));
            for b in &w.assets[..i] {
                assert!((p.x - b.placement.x).hypot(p.y - b.placement.y) >= c.min_spacing);
            }
        }
        let again = world(name, None);
        assert_eq!(again.mesh().vertices, w.mesh().vertices);
        let other = world(name, Some(99));
        assert_ne!(other.assets[0].placement, w.assets[0].placement);
    }
}

#[test]
fn same_distribution_same_positions_across_asset_types() {
    let a = world("rect-sparse-2", None);
    let b = world("helicoid-sparse-2", None);
    for (x, y) in a.assets.iter().zip(&b.assets) {
        assert_eq!((x.placement.x, x.placement.y), (y.placement.x, y.placement.y));
    }
}

#[test]
fn tree_library_has_at_least_15_distinct_models_of_4_to_7_m() {
    let (c, _) = config::load::<WorldConfig>("worlds", "tree-single").unwrap();
    assert!(c.tree.models >= 15);
    let mut sizes = Vec::new();
    for m in 0..c.tree.models {
        let mesh = sylva_env::world::tree::tree(m as u64, &c.tree);
        let (lo, hi) = mesh.aabb();
        let h = hi[2] - lo[2];
        assert!((3.5..=7.5).contains(&h), "model {m}: height {h}");
        assert!(mesh.triangles.len() > 200, "model {m}: {} triangles", mesh.triangles.len());
        sizes.push((mesh.triangles.len(), (h * 1000.0) as i32));
    }
    sizes.sort();
    sizes.dedup();
    assert_eq!(sizes.len(), c.tree.models, "models must differ");
}

#[test]
fn ground_truth_is_the_asset_shell_only() {
    let w = world("rect-single", None);
    assert_eq!(w.assets[0].kind, AssetKind::Rect);
    let spec = w.grid3(0.1, 6.0, 1.0);
    let gt = w.ground_truth(&spec);
    // A 2 m box at the origin from z = 0 to 2: four side faces on voxel boundaries x, y = ±1
    // (each belongs to the voxel above/after it) and the top at z = 2.
    let count = gt.data.iter().filter(|&&v| v != 0).count();
    // A 2 m box at the origin from z = 0 to 2: four side faces and the top, all lying on voxel
    // boundaries, so each marks one or two voxel layers: between 5 faces × 20 × 20 and twice that.
    assert!((5 * 20 * 20..=2 * 5 * 22 * 22).contains(&count), "{count}");
    // Nothing but the asset: no voxel outside the box's closed neighbourhood, no walls.
    for i in 0..gt.data.len() {
        if gt.data[i] != 0 {
            let p = spec.centre(spec.unlinear(i));
            assert!(p[0].abs() < 1.1 && p[1].abs() < 1.1 && p[2] < 2.1, "stray voxel at {p:?}");
        }
    }
    // The bottom is open: the ground layer holds only the side faces' footprint.
    let layer0 = (0..600 * 600).filter(|&c| gt.data[c * 60] != 0).count();
    assert!(layer0 <= 2 * 4 * 22, "{layer0}");
    // The interior of the box is empty (a shell, not a solid).
    let centre = spec.index_of([0.05, 0.05, 1.05]).unwrap();
    assert_eq!(gt.data[centre], 0);
    let (inner, outer) =
        (spec.index_of([0.95, 0.05, 1.05]).unwrap(), spec.index_of([1.05, 0.05, 1.05]).unwrap());
    assert!(gt.data[inner] == 1 || gt.data[outer] == 1);
}

/// The ground truth by brute force: every voxel of each triangle's bounding box, one voxel
/// wider on each side, through the same triangle–box test.
fn ground_truth_brute(w: &World, spec: &GridSpec<3>) -> Vec<u8> {
    use parry3d::bounding_volume::Aabb;
    use parry3d::math::Vec3;
    use parry3d::query::details::intersection_test_aabb_triangle;
    use parry3d::shape::Triangle;
    let (verts, mut gt) = (&w.mesh().vertices, vec![0u8; spec.len()]);
    for t in &w.mesh().triangles {
        let [a, b, c] = t.map(|i| verts[i as usize]);
        let tri = Triangle::new(Vec3::from(a), Vec3::from(b), Vec3::from(c));
        let lo = spec.cell_of(std::array::from_fn(|k| a[k].min(b[k]).min(c[k])));
        let hi = spec.cell_of(std::array::from_fn(|k| a[k].max(b[k]).max(c[k])));
        let r: [(i64, i64); 3] =
            std::array::from_fn(|k| ((lo[k] - 1).max(0), (hi[k] + 1).min(spec.shape[k] as i64 - 1)));
        for i in r[0].0..=r[0].1 {
            for j in r[1].0..=r[1].1 {
                for k in r[2].0..=r[2].1 {
                    let cell = [i as usize, j as usize, k as usize];
                    let mn: [f32; 3] = std::array::from_fn(|a| spec.origin[a] + cell[a] as f32 * spec.res);
                    let mx: [f32; 3] =
                        std::array::from_fn(|a| spec.origin[a] + (cell[a] + 1) as f32 * spec.res);
                    if intersection_test_aabb_triangle(&Aabb::new(Vec3::from(mn), Vec3::from(mx)), &tri) {
                        gt[spec.linear(cell)] = 1;
                    }
                }
            }
        }
    }
    gt
}

#[test]
fn ground_truth_equals_the_brute_force_rasterization() {
    // Faces on voxel boundaries (rect, cross), slanted and curved faces (helicoid), small
    // triangles (tree), on the map's grid and on one whose boundaries fall anywhere.
    for name in ["rect-single", "cross-single", "helicoid-single", "tree-single"] {
        let w = world(name, None);
        for spec in [w.grid3(0.1, 3.0, 1.0), GridSpec::new([-4.03, -3.61, -0.017], 0.07, [120, 110, 50])] {
            let fast = w.ground_truth(&spec).data;
            let brute = ground_truth_brute(&w, &spec);
            let marked = brute.iter().filter(|&&v| v != 0).count();
            assert!(marked > 100, "{name}: {marked}");
            assert!(
                fast == brute,
                "{name} at res {}: {} voxels differ",
                spec.res,
                fast.iter().zip(&brute).filter(|(a, b)| a != b).count()
            );
        }
    }
}

#[test]
fn helicoid_occludes_vertically_and_2d_slice_matches_3d_layer() {
    let w = world("helicoid-single", None);
    // A ray straight down from above the ramp's outer part hits the ramp, not the ground.
    let r = w.scene.cast([0.8, 0.0, 5.0], [0.0, 0.0, -1.0], 20.0).unwrap();
    assert!(r < 5.0 - 0.05, "{r}");
    let s3 = w.grid3(0.1, 6.0, 1.0);
    let gt3 = w.ground_truth(&s3);
    let s2 = sylva_env::grid::ground_spec(&s3);
    let gt2 = w.ground_truth_2d(&s2, 0.42);
    let k = 4; // the layer [0.4, 0.5) holds the lidar height
    for c in 0..s2.len() {
        assert_eq!(gt2.data[c], gt3.data[c * 60 + k]);
    }
    assert!(gt2.data.iter().any(|&v| v != 0));
}

/// The slice (and the fan of its assets' boxes, which lets a beam pointing at no asset skip
/// the mesh) give every horizontal ray the same hit as the whole mesh, bit for bit.
#[test]
fn horizontal_rays_hit_the_same_through_the_slice_as_through_the_whole_mesh() {
    use rand::{RngExt, SeedableRng};
    for name in ["tree-dense-1", "helicoid-sparse-1", "cross-dense-1"] {
        // `sliced` builds its slice at the lidar height; `whole` at a height with no triangle,
        // so its casts at the lidar height use the whole mesh.
        let (sliced, whole) = (world(name, Some(3)), world(name, Some(3)));
        let z = 0.42;
        assert_eq!(whole.scene.cast([0.0, 0.0, -50.0], [1.0, 0.0, 0.0], 1.0), None);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let h = sliced.half();
        let (mut hits, mut skipped) = (0, 0);
        for _ in 0..200 {
            let o = [rng.random_range(-h..h), rng.random_range(-h..h), z];
            let fan = sliced.scene.fan(o, 20.0).expect("a slice at the lidar height");
            for _ in 0..100 {
                let a: f32 = rng.random_range(0.0..std::f32::consts::TAU);
                let d = [a.cos(), a.sin(), 0.0];
                let w = whole.scene.cast(o, d, 20.0);
                for s in [sliced.scene.cast(o, d, 20.0), sliced.scene.cast_with(Some(&fan), o, d, 20.0)] {
                    assert_eq!(
                        s.map(f32::to_bits),
                        w.map(f32::to_bits),
                        "{name}: ray from {o:?} along {d:?}"
                    );
                }
                hits += w.is_some_and(|r| r < 20.0 && (o[0] + r * d[0]).abs() < h - 1e-3) as usize;
                skipped += fan.clear(d[0], d[1], 400.0) as usize;
            }
        }
        assert!(hits > 1000, "{name}: only {hits} rays hit an asset or the walls");
        assert!(skipped > 1000, "{name}: only {skipped} rays skipped the mesh");
    }
}

/// The robot's body tested against the band of heights it can touch gives the same answer as
/// against the whole mesh.
#[test]
fn body_clearance_is_the_same_through_the_band_as_through_the_whole_mesh() {
    use rand::{RngExt, SeedableRng};
    let zs = [0.15, 0.45, 0.75];
    for name in ["tree-dense-1", "helicoid-dense-1"] {
        // `banded` builds its band for `zs`; `whole` for other heights, so `zs` use the whole mesh.
        let (banded, whole) = (world(name, Some(4)), world(name, Some(4)));
        whole.scene.clear_of([0.0, 0.0], 0.4, &[5.0]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let h = banded.half();
        let mut blocked = 0;
        for _ in 0..20_000 {
            let p = [rng.random_range(-h..h), rng.random_range(-h..h)];
            let b = banded.scene.clear_of(p, 0.4, &zs);
            assert_eq!(b, whole.scene.clear_of(p, 0.4, &zs), "{name}: robot at {p:?}");
            blocked += !b as usize;
        }
        assert!(blocked > 500, "{name}: only {blocked} positions blocked");
    }
}

#[test]
fn the_site_world_has_a_car_park_with_a_few_assets_and_a_park_of_trees_and_bushes_around_it() {
    let w = world("site", None);
    let c = &w.config;
    let s = &c.site;
    assert_eq!((c.size, s.car_park, s.inside), (100.0, [90.0, 60.0], 8));
    assert_eq!(w.assets.len(), c.n_assets);
    let inside = |p: &sylva_env::world::Placement, m: f32| {
        p.x.abs() < s.car_park[0] / 2.0 - m && p.y.abs() < s.car_park[1] / 2.0 - m
    };
    let n_in = w.assets.iter().filter(|a| inside(&a.placement, 0.0)).count();
    assert_eq!(n_in, s.inside);
    // The inside ones keep the island margin from the car park's edge.
    assert_eq!(w.assets.iter().filter(|a| inside(&a.placement, s.island_margin)).count(), s.inside);
    let bushes = w.assets.iter().filter(|a| a.kind == AssetKind::Bush).count();
    let trees = w.assets.iter().filter(|a| a.kind == AssetKind::Tree).count();
    assert_eq!(bushes + trees, c.n_assets);
    assert!((15..=35).contains(&bushes), "{bushes} bushes of {}", c.n_assets);
    for (i, a) in w.assets.iter().enumerate() {
        for b in &w.assets[..i] {
            let (p, q) = (a.placement, b.placement);
            assert!((p.x - q.x).hypot(p.y - q.y) >= c.min_spacing);
        }
    }
    // A bush is low: its mesh stays below the bush height range times the largest scale.
    for a in w.assets.iter().filter(|a| a.kind == AssetKind::Bush) {
        let top = w.mesh().triangles[a.triangles.clone()]
            .iter()
            .flat_map(|t| t.iter().map(|&v| w.mesh().vertices[v as usize][2]))
            .fold(0.0f32, f32::max);
        assert!(top <= c.bush.height[1] * c.scale_z[1] * 1.2, "bush {top} m high");
    }
    // The same seed, the same site.
    let again = world("site", None);
    assert_eq!(format!("{:?}", again.assets[5].placement), format!("{:?}", w.assets[5].placement));
}

#[test]
fn a_misaligned_frame_moves_poses_in_proportion_to_their_distance_from_the_centre() {
    use sylva_env::robot::{FrameError, Pose};
    assert!(FrameError::new(0.0, 3).is_none());
    let f = FrameError::new(1.0, 3).unwrap();
    let at = |x: f32, y: f32| {
        let p = Pose::new(x, y, 0.3);
        let q = f.apply(&p, 0.0);
        ((q.x - p.x).powi(2) + (q.y - p.y).powi(2) + (q.z - p.z).powi(2)).sqrt()
    };
    assert!(at(0.0, 0.0) < 1e-6);
    let (d10, d20) = (at(10.0, 5.0), at(20.0, 10.0));
    assert!((d20 - 2.0 * d10).abs() < 1e-4, "{d10} {d20}");
    // A rotation by 1° displaces a point at distance r by at most 2 r sin(0.5°).
    let r = 10f32.hypot(5.0);
    assert!(d10 > 0.0 && d10 <= 2.0 * r * 0.5f32.to_radians().sin() + 1e-5, "{d10}");
}
