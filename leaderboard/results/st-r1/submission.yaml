name: st-r1
kind: from-scratch
pretraining_data: null
trained_on_eval_data: false
n_params: 197408
code: dynfm built-in `st-r1`
notes: the first recipe's results (docs/recipe.md), renamed from st to st-r1 on 2026-12-15;
  st now names the second recipe
