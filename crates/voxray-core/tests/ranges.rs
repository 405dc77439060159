//! The value ranges stored with a volume (`blocks::Ranges`): a streaming
//! writer's (`RangeBuilder`, plane by plane) equal the union of the dense
//! level's blocks; the stored form reads back and refuses damaged files.

use voxray_core::blocks::{fuzz_ranges, Blocks, RangeBuilder, Ranges, GROUP};
use voxray_core::{Volume, VoxelData};

fn volume(dims: [usize; 3], data: VoxelData) -> Volume {
    Volume::new("ranges", dims, [1.0; 3], data).unwrap()
}

fn built(v: &Volume) -> Ranges {
    let plane = v.dims[0] * v.dims[1];
    let mut b = RangeBuilder::new(v.dims);
    for z in 0..v.dims[2] {
        match &v.data {
            VoxelData::U8(d) => b.plane(&d[z * plane..(z + 1) * plane]).unwrap(),
            VoxelData::I16(d) => b.plane(&d[z * plane..(z + 1) * plane]).unwrap(),
            VoxelData::F32(d) => b.plane(&d[z * plane..(z + 1) * plane]).unwrap(),
            _ => unreachable!(),
        }
    }
    b.finish().unwrap()
}

#[test]
fn planes_give_the_union_of_the_blocks() {
    for dims in [
        [70, 45, 33],
        [33, 2, 65],
        [2, 2, 2],
        [96, 64, 32],
        [97, 65, 34],
    ] {
        let n = dims[0] * dims[1] * dims[2];
        let hash = |i: usize| ((i.wrapping_mul(2654435761)) >> 9) as u32;
        // Mostly zero, with a few values here and there, so groups differ.
        let u8s: Vec<u8> = (0..n)
            .map(|i| {
                if hash(i) % 97 == 0 {
                    (hash(i) >> 8) as u8
                } else {
                    0
                }
            })
            .collect();
        let i16s: Vec<i16> = u8s
            .iter()
            .enumerate()
            .map(|(i, &x)| x as i16 * 37 - (i % 5) as i16)
            .collect();
        for v in [
            volume(dims, VoxelData::U8(u8s.into())),
            volume(dims, VoxelData::I16(i16s.into())),
        ] {
            let from_blocks = Ranges::from_blocks(dims, &Blocks::new(&v).unwrap()).unwrap();
            assert_eq!(built(&v), from_blocks, "{dims:?} {:?}", v.scalar_type());
            assert_eq!(from_blocks.count, Ranges::count_for(dims));
        }
    }
    // Float blocks carry a rounding margin: the planes' ranges lie inside them.
    let dims = [40, 21, 35];
    let f: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|i| (i as f32 * 0.37).sin() * 1e3)
        .collect();
    let v = volume(dims, VoxelData::F32(f.into()));
    let (a, b) = (
        built(&v),
        Ranges::from_blocks(dims, &Blocks::new(&v).unwrap()).unwrap(),
    );
    for g in 0..a.min.len() {
        assert!(b.min[g] <= a.min[g] && a.max[g] <= b.max[g] && b.max[g] - a.max[g] < 0.01);
    }
}

#[test]
fn blocks_from_ranges_take_their_groups_range() {
    let dims = [70, 45, 33];
    let n = dims[0] * dims[1] * dims[2];
    let v = volume(
        dims,
        VoxelData::U8((0..n).map(|i| (i % 251) as u8).collect::<Vec<_>>().into()),
    );
    let exact = Blocks::new(&v).unwrap();
    let r = Ranges::from_blocks(dims, &exact).unwrap();
    let coarse = Blocks::from_ranges(v.scalar_type(), &r).unwrap();
    assert_eq!(coarse.count, exact.count);
    let c = exact.count;
    for bz in 0..c[2] {
        for by in 0..c[1] {
            for bx in 0..c[0] {
                let b = bx + c[0] * (by + c[1] * bz);
                let g = r.index([bx / GROUP, by / GROUP, bz / GROUP]);
                assert_eq!((coarse.min[b], coarse.max[b]), (r.min[g], r.max[g]));
                assert!(coarse.min[b] <= exact.min[b] && exact.max[b] <= coarse.max[b]);
            }
        }
    }
}

#[test]
fn the_stored_form_reads_back_and_refuses_damage() {
    let dims = [70, 45, 33];
    let n = dims[0] * dims[1] * dims[2];
    let v = volume(
        dims,
        VoxelData::U8((0..n).map(|i| (i / 700) as u8).collect::<Vec<_>>().into()),
    );
    let r = Ranges::from_blocks(dims, &Blocks::new(&v).unwrap()).unwrap();
    let bytes = r.to_bytes();
    let path = std::path::Path::new("level.ranges");
    assert_eq!(Ranges::from_bytes(path, &bytes, dims).unwrap(), r);
    assert_eq!(fuzz_ranges(&bytes).unwrap(), r.min.len());
    let err = |b: &[u8], d: [usize; 3]| Ranges::from_bytes(path, b, d).unwrap_err().to_string();
    let e = err(&bytes, [70, 45, 34]);
    assert!(
        e.contains("level.ranges") && e.contains("not of this level"),
        "{e}"
    );
    let e = err(&bytes[..bytes.len() - 1], dims);
    assert!(e.contains("bytes of ranges"), "{e}");
    assert!(err(&bytes[..20], dims).contains("cut short"));
    assert!(err(b"NRRD0004\n", dims).contains("not a voxray value-range file"));
    let mut swapped = bytes.clone();
    let at = 16 + 24;
    swapped[at..at + 4].copy_from_slice(&1e9f32.to_le_bytes());
    assert!(err(&swapped, dims).contains("not one"));
    // Sizes far past the bytes are refused before anything is allocated.
    let mut huge = bytes[..16].to_vec();
    for _ in 0..3 {
        huge.extend_from_slice(&(1u64 << 40).to_le_bytes());
    }
    let e = err(&huge, [1 << 40; 3]);
    assert!(
        e.contains("too large") || e.contains("bytes of ranges"),
        "{e}"
    );
    for f in ["small.ranges", "one.ranges"] {
        let b = std::fs::read(format!(
            "{}/tests/fixtures/ranges/{f}",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        assert!(fuzz_ranges(&b).unwrap() >= 1, "{f}");
    }
}
