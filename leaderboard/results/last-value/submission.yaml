name: last-value
kind: from-scratch
pretraining_data: null
trained_on_eval_data: false
n_params: null
code: docs/submitting.md (the LastValue example, run as my_model.py:LastValue)
notes: the dozen-line model of the how-to-submit guide
