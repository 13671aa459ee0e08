name: fm-ft-r1
kind: fine-tuned
pretraining_data:
- rkhs-pretrain
trained_on_eval_data: false
n_params: 3350560
code: dynfm built-in `fm-ft-r1`
notes: the first recipe's results (docs/recipe.md), renamed from fm-ft to fm-ft-r1
  on 2026-12-15; fm-ft now names the second recipe
