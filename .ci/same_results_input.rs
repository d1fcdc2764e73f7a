// The set inputs as the checkout's `NetworkInput` takes them: named (0.2).
fn make_input<F: dme::Scalar>(
    sets: Vec<(String, SetBatch<F>)>,
    flat: Option<Array2<F>>,
) -> dme::NetworkInput<F> {
    dme::NetworkInput::new(sets.iter().map(|(n, s)| (n.as_str(), s.clone())).collect(), flat)
        .expect("input")
}
