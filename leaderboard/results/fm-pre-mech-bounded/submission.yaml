name: fm-pre-mech-bounded
kind: zero-shot
pretraining_data:
- rkhs-pretrain
- rkhs-mech
trained_on_eval_data: false
n_params: 3357728
code: dynfm built-in `fm-pre-mech-bounded`
notes: ''
