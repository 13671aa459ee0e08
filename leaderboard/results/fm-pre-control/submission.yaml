name: fm-pre-control
kind: zero-shot
pretraining_data:
- rkhs-pretrain
- rkhs-control
trained_on_eval_data: false
n_params: 3350560
code: dynfm built-in `fm-pre-control`
notes: ''
