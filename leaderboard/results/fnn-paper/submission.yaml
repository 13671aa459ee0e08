name: fnn-paper
kind: from-scratch
pretraining_data: null
trained_on_eval_data: false
n_params: 31076
code: dynfm built-in `fnn-paper`
notes: ''
