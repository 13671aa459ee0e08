name: st
kind: from-scratch
pretraining_data: null
trained_on_eval_data: false
n_params: 200096
code: dynfm built-in `st`
notes: ''
