use super::*;
use proptest::prelude::*;

fn gray(w: u32, h: u32, px: &[u8]) -> Frame {
    Frame::Gray(::image::GrayImage::from_raw(w, h, px.to_vec()).expect("size"))
}

#[test]
fn luma_matches_opencv_fixed_point() {
    // Values worked out with OpenCV's formula (4899 R + 9617 G + 1868 B + 8192) >> 14.
    assert_eq!(luma(0, 0, 0), 0);
    assert_eq!(luma(255, 255, 255), 255);
    assert_eq!(luma(0, 255, 0), 150); // (2452335 + 8192) >> 14 = 150.18…
    assert_eq!(luma(255, 0, 0), 76); // (1249245 + 8192) >> 14 = 76.7…
    assert_eq!(luma(0, 0, 255), 29); // (476340 + 8192) >> 14 = 29.57…
    assert_eq!(luma(10, 20, 30), 18); // (48990 + 192340 + 56040 + 8192) >> 14 = 18.65…
}

#[test]
fn roi_outside_or_empty_frame_is_an_error() {
    let f = gray(4, 3, &[0; 12]);
    let err = RoiView::new(
        &f,
        Roi {
            x: 2,
            y: 0,
            width: 3,
            height: 1,
        },
    )
    .unwrap_err();
    assert_eq!(
        err,
        PreprocessError::RoiOutside {
            roi: Roi {
                x: 2,
                y: 0,
                width: 3,
                height: 1
            },
            width: 4,
            height: 3
        }
    );
    assert!(matches!(
        RoiView::new(
            &f,
            Roi {
                x: 0,
                y: 0,
                width: 0,
                height: 1
            }
        ),
        Err(PreprocessError::RoiOutside { .. })
    ));
    let empty = Frame::Gray(::image::GrayImage::new(0, 0));
    assert!(matches!(
        RoiView::full(&empty),
        Err(PreprocessError::EmptyFrame { .. })
    ));
}

#[test]
fn median_removes_salt_and_keeps_edges() {
    // A single bright pixel vanishes; a 3-wide bright bar survives.
    let mut px = vec![0u8; 7 * 7];
    px[3 * 7 + 1] = 255;
    for y in 0..7 {
        for x in 4..7 {
            px[y * 7 + x] = 200;
        }
    }
    let f = gray(7, 7, &px);
    let m = median3x3(&grayscale(&RoiView::full(&f).expect("view")));
    assert_eq!(m.get_pixel(1, 3).0[0], 0);
    assert_eq!(m.get_pixel(5, 3).0[0], 200);
    // The bar's left column keeps 6 of 9 bright neighbours → 200; its outside neighbour 3 of 9 → 0.
    assert_eq!(m.get_pixel(4, 0).0[0], 200);
    assert_eq!(m.get_pixel(3, 0).0[0], 0);
}

#[test]
fn median_replicates_borders() {
    // Corner pixel (0,0): the replicated window is {a,a,b,a,a,b,c,c,d} for a 2x2 image a b / c d.
    let f = gray(2, 2, &[10, 20, 30, 40]);
    let m = median3x3(&grayscale(&RoiView::full(&f).expect("view")));
    // window of (0,0): 10 10 20 / 10 10 20 / 30 30 40 → sorted 10 10 10 10 20 20 30 30 40 → 20
    assert_eq!(m.get_pixel(0, 0).0[0], 20);
    // (1,1): 10 20 20 / 30 40 40 / 30 40 40 → 10 20 20 30 30 40 40 40 40 → 30
    assert_eq!(m.get_pixel(1, 1).0[0], 30);
}

#[test]
fn threshold_is_strictly_above() {
    let f = gray(3, 1, &[59, 60, 61]);
    let b = threshold(&grayscale(&RoiView::full(&f).expect("view")), 60);
    assert_eq!(b.ones().collect::<Vec<_>>(), vec![(2, 0)]);
}

fn reference(view: &RoiView, t: u8) -> Bitmap {
    threshold(&median3x3(&grayscale(view)), t)
}

#[test]
fn binarize_marks_words_past_the_first_64_of_a_wide_row() {
    // 4200 columns: 66 words, 68 with the padding, so a row's marks take two mask words. Pixels on
    // both sides of column 63·64 (padded words 63 and 64, either side of the first mask word) and at the far end.
    let (w, h) = (4200u32, 5u32);
    let lit = |x: u32, y: u32| {
        (4020..4050).contains(&x) && (1..4).contains(&y)
            || x >= w - 3
            || (x * 7 + y).is_multiple_of(97)
    };
    let px: Vec<u8> = (0..w * h)
        .map(|i| if lit(i % w, i / w) { 200 } else { 10 })
        .collect();
    let f = gray(w, h, &px);
    let v = RoiView::full(&f).expect("view");
    let (binary, occupied) = binarize_occupied(&v, 100);
    assert_eq!(binary, reference(&v, 100));
    assert!(binary.get(4030, 2) && binary.get(4040, 2) && binary.get(4199, 2));
    assert_eq!(occupied, Occupancy::of(&binary));
    assert_eq!(binary.vertical_runs_in(&occupied), binary.vertical_runs());
}

proptest! {
    #[test]
    fn binarize_equals_gray_median_threshold_rgb(
        w in 1usize..150, h in 1usize..12, t in 0u8..255, seed in any::<u64>(), density in 0u32..100,
    ) {
        // Sparse bright pixels on a dark background, like a stripe with noise.
        let mut s = seed | 1;
        let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
        let px: Vec<u8> = (0..w * h * 3).map(|_| {
            let r = next();
            if (r % 100) < density as u64 { (r >> 8) as u8 } else { (r >> 16) as u8 % 40 }
        }).collect();
        let f = Frame::Rgb(::image::RgbImage::from_raw(w as u32, h as u32, px).expect("size"));
        let v = RoiView::full(&f).expect("view");
        let (binary, occupied) = binarize_occupied(&v, t);
        prop_assert_eq!(&binary, &reference(&v, t));
        // The words marked are exactly those holding foreground.
        prop_assert_eq!(occupied, Occupancy::of(&binary));
        // The baseline (SSE2) dark test gives the AVX2 one's bits, wherever this runs.
        let (baseline, dispatched) = (threshold_bits_of::<3, false>(&v, t), threshold_bits(&v, t));
        prop_assert_eq!(baseline.bits, dispatched.bits);
        prop_assert_eq!(baseline.occupied, dispatched.occupied);
    }

    #[test]
    fn binarize_equals_reference_gray_and_sub_roi(
        w in 3usize..140, h in 3usize..10, t in 0u8..255, seed in any::<u64>(),
    ) {
        let mut s = seed | 1;
        let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
        let px: Vec<u8> = (0..w * h).map(|_| next() as u8).collect();
        let f = gray(w as u32, h as u32, &px);
        let roi = Roi { x: 1, y: 1, width: w as u32 - 2, height: h as u32 - 1 };
        let v = RoiView::new(&f, roi).expect("view");
        prop_assert_eq!(binarize(&v, t), reference(&v, t));
    }
}
