# silverbox-hw: the Silverbox benchmark (an electronic Duffing oscillator), nonlinearbenchmark.org, windows of 64 samples.
id: silverbox-hw
version: v1
builder: sysid-benchmark
title: Silverbox (electronic Duffing oscillator, Wigren & Schoukens 2013), input voltage to output voltage
source: recorded
has_simulator: false
schema:
  L: 64
  d_x: 1
  d_u: 1
  state_names: [y]
  state_units: [V]
  action_names: [u]
  action_units: [V]
generator:
  dt: 0.0016384                  # s: fs = 10^7 / 2^14 = 610.35 Hz
  stride: 32                     # windows of 64 samples overlap by half
  params: {benchmark: silverbox, output: V2, input: V1}
splits:
  by: sample-range               # SNLS80mV: the first 40,700 samples (the "arrow") are the test record
  train: {file: SNLS80mV.csv, input: V1, output: V2, start: 40700, stop: 121072}
  val:   {file: SNLS80mV.csv, input: V1, output: V2, start: 121072, stop: 131072}   # the last 10,000 estimation samples
  test:  {file: SNLS80mV.csv, input: V1, output: V2, start: 0, stop: 40700, cover_end: true}
seed: 4001
protocol:
  fractions: [0.02, 0.1, 1.0]
  repeats: 20
# Upstream (Forgione, pytorch-ident @ f00d79f, MIT; the data of nonlinearbenchmark.org's Silverbox)
upstream:
  - {path: SNLS80mV.csv, sha256: ae62d5a91230c10f76e6dd02c8a4fac3c9d4d8a95fbf50e87cb0c4885003e0f1, url: 'https://raw.githubusercontent.com/forgi86/pytorch-ident/f00d79ff8c6cb96d094d9ea1c079d4dcbf9a67e0/examples/statespace/silverbox/SilverboxFiles/SNLS80mV.csv'}
