name: lr-paper
kind: from-scratch
pretraining_data: null
trained_on_eval_data: false
n_params: 644
code: dynfm built-in `lr-paper`
notes: ''
