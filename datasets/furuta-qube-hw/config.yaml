# furuta-qube-hw: 48 real Quanser QUBE-Servo 2 runs (Dahdah & Forbes 2023), processed to 100 Hz windows.
id: furuta-qube-hw
version: v1
builder: furuta-qube
title: Real Furuta pendulum (Quanser QUBE-Servo 2) recordings under a balancing PD controller, voltage input
source: recorded
has_simulator: false
schema:
  L: 64
  d_x: 4
  d_u: 1
  state_names: [theta_arm, alpha_pend, theta_arm_dot, alpha_pend_dot]
  state_units: [rad, rad, rad/s, rad/s]
  action_names: [voltage]
  action_units: [V]
generator:
  time: t
  states: [theta, alpha, theta_dot, alpha_dot]   # the upstream column names (velocities derived)
  actions: [plant_input]                         # the voltage actually applied (saturated at 10 V)
  derive:                                        # velocities by a filtered difference (not logged)
    theta_dot: {from: theta}
    alpha_dot: {from: alpha}
  skip_rows: 500                                 # as the authors: the first second is start-up
  resample: {factor: 5}                          # 500 Hz -> 100 Hz (dt = 0.01 s)
  filter: {cutoff_hz: 25.0, order: 4}            # zero-phase Butterworth, anti-alias and velocity filter
  stride: 32                                     # windows of 64 samples overlap by half
  gap_tolerance: 0.5
  on_bad_file: refuse
splits: {by: run, val_runs: 5, test_runs: 8}     # a seeded permutation of the 48 runs
runs_per_shard: 8
seed: 2001
protocol:
  fractions: [0.02, 0.1, 1.0]
  repeats: 20
presets:
  small:
    max_runs_per_split: 2
# Upstream (Dahdah & Forbes, closed_loop_koopman @ 0b64a62, MIT): path relative to dataset/controller_20230828/
upstream:
  - {path: qube_20230828T150615_434_696_394.csv, sha256: 706189b4ca1be5595071db23dbf694e91f46fd7bd6c493a189bf68a559179d98, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T150615_434_696_394.csv'}
  - {path: qube_20230828T150709_610_277_801.csv, sha256: f9e6501c943e8a2aae6d94dbc19f728c718cacc77267c66b88701e23c2e8e08b, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T150709_610_277_801.csv'}
  - {path: qube_20230828T161155_317_133_447.csv, sha256: 6650c643baecf6b6d2dec570a4d72c2979526a8cb64bb384ca442a17e8eee9a8, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161155_317_133_447.csv'}
  - {path: qube_20230828T161301_532_620_833.csv, sha256: 90fca344320f4e1fea968ba5671ca827b6da44fca7558d2c4aaed6ea6d665417, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161301_532_620_833.csv'}
  - {path: qube_20230828T161334_640_863_527.csv, sha256: fa5e7ff533d3777cafa812efdcf1a20ffe070b553c5af2c2e2630fe3fcf55004, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161334_640_863_527.csv'}
  - {path: qube_20230828T161408_751_866_301.csv, sha256: 73d3297b55284e67a945fa852806d80efe4eb2f0d368195c0ca3e6eb4724cad7, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161408_751_866_301.csv'}
  - {path: qube_20230828T161441_859_110_994.csv, sha256: e63545c58b0dfce4b7581341727aa5d6eab50778c33809746d08930b5c461914, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161441_859_110_994.csv'}
  - {path: qube_20230828T161513_963_395_607.csv, sha256: b886272fac9d876c17eba4e51e0da3103fd8b01577565cbd76a8a4fe0ab3226e, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161513_963_395_607.csv'}
  - {path: qube_20230828T161548_079_356_264.csv, sha256: 28a94d9205f4c01d96d1a517ac6c83e12689e4626a192d87d99547d1bab71ee0, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161548_079_356_264.csv'}
  - {path: qube_20230828T161622_193_119_120.csv, sha256: 5cde0e78f570937d0fd4cb1f47441b1e64458188b0c0a2e166b882419a3e9adf, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161622_193_119_120.csv'}
  - {path: qube_20230828T161658_307_080_776.csv, sha256: 216752711f75b228afc43c2dd0207f83aec2e1c75d12ee24580cfa4fd558535b, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161658_307_080_776.csv'}
  - {path: qube_20230828T161809_536_603_090.csv, sha256: 61daa7f8f69b3e21ea32b7bf85e09550e35631ff9a4101ea75cfaa0324b486d9, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161809_536_603_090.csv'}
  - {path: qube_20230828T161843_650_565_746.csv, sha256: 30bb3ff63922e12b175deae81158520caf96c49cdd71c2758a939906285b062b, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161843_650_565_746.csv'}
  - {path: qube_20230828T161918_761_567_321.csv, sha256: e70e92c725f82b06ff9d93f2acbb023b6d39ff42d78d2d868b914fe81397264c, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161918_761_567_321.csv'}
  - {path: qube_20230828T161951_872_570_096.csv, sha256: 33586c8e7a0e3e41aec1da9aa0ddc82d6af4c506ef357e6115fc76782c1d1e49, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T161951_872_570_096.csv'}
  - {path: qube_20230828T162054_076_821_556.csv, sha256: 0ee79c584382cc7b3887c94bee739234d23112d416bff90b1f1d15e2d319d323, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162054_076_821_556.csv'}
  - {path: qube_20230828T162129_187_824_132.csv, sha256: 3c5f84adcd1f7592f965b0efec529387f6cce241d66bb5434da6fc30df4b7be8, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162129_187_824_132.csv'}
  - {path: qube_20230828T162407_709_649_789.csv, sha256: 9e2e6c26e6e4f8538dc3a597d7b4ad84fdaa60f44387eedc246e6f9ea6b8662e, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162407_709_649_789.csv'}
  - {path: qube_20230828T162441_820_652_365.csv, sha256: 7c565fd8857b1828219f7ecd468a472fb8e6429b7baf0bf95167ec74613f6a5f, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162441_820_652_365.csv'}
  - {path: qube_20230828T162515_928_895_059.csv, sha256: 1888c9f3491916aff2566afa178dd8095a9c42cb37cfa6c2a8cce4a71d4df580, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162515_928_895_059.csv'}
  - {path: qube_20230828T162549_043_857_715.csv, sha256: 1fe09c581986baeb5530ddcd4d15c6c365d9c6a8fabeca28737fe1d885d059f2, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162549_043_857_715.csv'}
  - {path: qube_20230828T162623_151_101_408.csv, sha256: 7422f2665fd55fda3b6f9ea2318556c00d2e634ba03ace7cbce04247d8b64817, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162623_151_101_408.csv'}
  - {path: qube_20230828T162659_265_862_065.csv, sha256: c9c884d6585eb811ecdc71891ca98dadc813a4cc1edb40870030a6effff85c60, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162659_265_862_065.csv'}
  - {path: qube_20230828T162735_383_583_803.csv, sha256: 858772fef94da2433aec32d3448b39d3b6c2d31d012da9bdf14c387948e9f4c0, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162735_383_583_803.csv'}
  - {path: qube_20230828T162807_494_586_378.csv, sha256: 09b8bad6f4ad08cc2741623863cef4ba6f8e8f4d104a5a6cddb8730e98e90ddf, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162807_494_586_378.csv'}
  - {path: qube_20230828T162850_634_019_088.csv, sha256: 1e2638d87feebc2b3191ccdd4b900cd3c8a9a819ee68c0bbbb4bae1b47e6440b, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162850_634_019_088.csv'}
  - {path: qube_20230828T162922_739_503_699.csv, sha256: effaa78dfc1ab6ff44747aa7b5ef1e40afee28ccf92b51743a40ec6be2a4ad28, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162922_739_503_699.csv'}
  - {path: qube_20230828T162957_853_265_356.csv, sha256: 4684a706235a3e920e3de035601006f7682c40a2bbaa90f3aafac465457d9640, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T162957_853_265_356.csv'}
  - {path: qube_20230828T163031_964_268_131.csv, sha256: a7cc28f23c6c02041b13b47de6d5671fe99befdf9a11bcde4b2274264833b863, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163031_964_268_131.csv'}
  - {path: qube_20230828T163105_076_271_706.csv, sha256: 3549924ff41a8080dc11700b4cac5ccf18b189d47113ef4b2aee1f149bfaaed5, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163105_076_271_706.csv'}
  - {path: qube_20230828T163141_187_473_481.csv, sha256: c68b0f50ab85ac0c444b7a52c318ddfd65e41e513031b2fe5da0b9954fb2e452, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163141_187_473_481.csv'}
  - {path: qube_20230828T163217_305_994_219.csv, sha256: cfd32689fc4b9960ff74a132e5e3780c193a70b9e69e69308c186601b0949726, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163217_305_994_219.csv'}
  - {path: qube_20230828T163254_426_474_838.csv, sha256: 0a4af977b39231e275bde829065522e713d34171670b232b1f0f429f8b049bf0, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163254_426_474_838.csv'}
  - {path: qube_20230828T163331_553_670_422.csv, sha256: 4cd857406acc0577eaa43ffaa33dadf56382c99a56ad5bdcc72ebde5e74ddb1a, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163331_553_670_422.csv'}
  - {path: qube_20230828T163412_683_627_087.csv, sha256: 92cafc6a722a740bf8c8154920aca6a134eb25044845a28002d26570d2c8ff50, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163412_683_627_087.csv'}
  - {path: qube_20230828T163524_906_831_436.csv, sha256: 1e964081c4b6c448cdbb44fe3ffc1e9f2faab871ee24402f0f5dc0bfd5493a3d, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163524_906_831_436.csv'}
  - {path: qube_20230828T163558_031_071_138.csv, sha256: 5bab8935f2d4d9a8a383b838e4357a4e4a36a3db2a2e6d5e03e672abf8ea1746, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163558_031_071_138.csv'}
  - {path: qube_20230828T163633_142_074_713.csv, sha256: ea365d6cb5fcfb35858c7ebde68e6ce73fd801c2f06c98a55579afcf85b898c8, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163633_142_074_713.csv'}
  - {path: qube_20230828T163707_256_035_370.csv, sha256: dd78641d76af73d76de5b334161f2a426456271b3ff4b87560bf845d9fc0a4da, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163707_256_035_370.csv'}
  - {path: qube_20230828T163813_468_563_874.csv, sha256: 1995a1d90b9f9edab9ce8e3f87c31f8c499462554c0d48cace6dffd970b94353, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163813_468_563_874.csv'}
  - {path: qube_20230828T163847_589_043_494.csv, sha256: 9b5452d4990cea40c5b5fbd47699650f83d956293e79d0a814315254eb23dbc7, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163847_589_043_494.csv'}
  - {path: qube_20230828T163922_700_046_070.csv, sha256: 78d6d9a2b95d58f954510239480ed136bf743fa3bc778a80220251b6a4277cd1, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163922_700_046_070.csv'}
  - {path: qube_20230828T163955_808_289_763.csv, sha256: 263cd5ef5e58f20bd7e2bea2d9eed9cb1418699f7360eaab244190756f3fd637, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T163955_808_289_763.csv'}
  - {path: qube_20230828T164031_922_251_420.csv, sha256: b326341b00f418122b0d61f88ad9c147d0a9a5ebdea8234b771f72073582b366, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T164031_922_251_420.csv'}
  - {path: qube_20230828T164323_488_741_938.csv, sha256: 0c3e900783135be8cb0817574507cfd4bdf3fa1f5c51156c9aed3bcae5d22ba2, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T164323_488_741_938.csv'}
  - {path: qube_20230828T164355_593_226_551.csv, sha256: 8662c350ea53c83847ba1a09f702d10682d5b3101fcc908976e16dac95d37577, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T164355_593_226_551.csv'}
  - {path: qube_20230828T164431_704_229_326.csv, sha256: 35778dd66027ac81c7d4c397ebdcc28edcbf44dbe76aa799b08a2db1bbe392d3, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T164431_704_229_326.csv'}
  - {path: qube_20230828T164508_818_190_982.csv, sha256: ede3811376a862a799cd677a106b4e8ac3d48e0dd4dbac31bd8f8c813fb07cde, url: 'https://raw.githubusercontent.com/decargroup/closed_loop_koopman/0b64a62e7f302441ce3580143a44d9d87c83532c/dataset/controller_20230828/qube_20230828T164508_818_190_982.csv'}
