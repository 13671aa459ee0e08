name: fm-pre
kind: zero-shot
pretraining_data:
- rkhs-pretrain
trained_on_eval_data: false
n_params: null
code: dynfm built-in `fm-pre`
notes: ''
