name: fm-ft-control
kind: fine-tuned
pretraining_data:
- rkhs-pretrain
- rkhs-control
trained_on_eval_data: false
n_params: 3350560
code: dynfm built-in `fm-ft-control`
notes: ''
