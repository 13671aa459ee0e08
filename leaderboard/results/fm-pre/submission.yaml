name: fm-pre
kind: zero-shot
pretraining_data:
- rkhs-pretrain
trained_on_eval_data: false
n_params: 3355680
code: dynfm built-in `fm-pre`
notes: ''
