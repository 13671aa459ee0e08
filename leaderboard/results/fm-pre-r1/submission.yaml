name: fm-pre-r1
kind: zero-shot
pretraining_data:
- rkhs-pretrain
trained_on_eval_data: false
n_params: 3350560
code: dynfm built-in `fm-pre-r1`
notes: the first recipe's results (docs/recipe.md), renamed from fm-pre to fm-pre-r1
  on 2026-12-15; fm-pre now names the second recipe
