name: context-lr
kind: reference
pretraining_data: null
trained_on_eval_data: false
n_params: 0
code: dynfm built-in `context-lr`
notes: ''
