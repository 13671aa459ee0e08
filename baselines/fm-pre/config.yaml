# How `fm-pre` is built (the second recipe, docs/recipe.md): dynfm.models.get("fm-pre") loads
# model.safetensors + config.json from this folder, or from checkpoint= / $DYNFM_FM_PRE.
# Zero-shot: fit does nothing. The first recipe's checkpoint is fm-pre-r1 (baselines/fm-pre-r1).
model: fm-pre
kind: zero-shot
options: {}
# How the weights in this folder were made (README.md has the budget table, generated from
# config.json). Stages 1-2 are fm-pre-r1's (the first recipe, on rkhs-pretrain: see
# baselines/fm-pre-r1/config.yaml); stage 3 grows that network into fm-3.4m-r2 (residual head,
# level/scale inputs) and pretrains it further on rkhs-pretrain. The commands name the folders
# of then: baselines/fm-pre was the first recipe's checkpoint (now baselines/fm-pre-r1), and
# baselines/fm-pre-r2 is this folder.
pretraining:
  stage3: >-
    dynfm train pretrain --dataset rkhs-pretrain@v1 --model fm-3.4m-r2 --init-from baselines/fm-pre
    --out runs/fm-pre-r2 --steps 4250 --batch-size 64 --lr 5e-4 --warmup-steps 200
    --max-seconds 7800 --ckpt-every 250 --val-every 250 --log-every 50 --loss-units data
    --huber-delta 2 --val-metric mse --augment-flip --augment-permute --precision auto
    --threads 1 --seed 2 --release baselines/fm-pre-r2 --release-dtype bf16
  stage3_resumed: >-
    restarted twice at a checkpoint with a shorter schedule (--steps 5000, then
    --steps 4250 --max-seconds 7800); stage3 above is the last command
