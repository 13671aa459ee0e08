# cascaded-tanks-hw: the Cascaded Tanks benchmark (two water tanks with overflow), nonlinearbenchmark.org, windows of 64 samples.
id: cascaded-tanks-hw
version: v1
builder: sysid-benchmark
title: Cascaded Tanks with overflow (Schoukens, Mattsson, Wigren & Noël 2016), pump voltage to lower tank level sensor voltage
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
  dt: 4.0                        # s
  dt_column: Ts                  # the file states its sample time in the first row of Ts
  stride: 32
  params: {benchmark: cascaded-tanks}
splits:
  by: sample-range               # the benchmark's division: uEst/yEst for estimation, uVal/yVal the test record
  train: {file: dataBenchmark.csv, input: uEst, output: yEst, start: 0, stop: 768}
  val:   {file: dataBenchmark.csv, input: uEst, output: yEst, start: 768, stop: 1024}   # the last 256 estimation samples
  test:  {file: dataBenchmark.csv, input: uVal, output: yVal, start: 0, stop: 1024, cover_end: true}
seed: 4002
protocol:
  fractions: [0.1, 1.0]          # 23 training windows: 0.1 is 2 windows, smaller fractions would repeat it
  repeats: 20
# Upstream (Forgione, sysid-neural-structures-fitting @ 886c969, MIT; the data of nonlinearbenchmark.org's Cascaded Tanks)
upstream:
  - {path: dataBenchmark.csv, sha256: ef2388ed822f3aef4aa80d6b0f2b466dd80b361786b3eafc7a2957c31ea323a7, url: 'https://raw.githubusercontent.com/forgi86/sysid-neural-structures-fitting/886c969c03e86422b8a81d9e826b5745a4934bb0/examples/CTS_example/data/dataBenchmark.csv'}
