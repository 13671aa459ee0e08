# How `fm-pre-mech` is built: dynfm.models.get("fm-pre-mech") loads model.safetensors + config.json
# from this folder, or from checkpoint= / $DYNFM_FM_PRE_MECH. Zero-shot: fit does nothing.
model: fm-pre-mech
kind: zero-shot
options: {}
# How the weights in this folder were made (README.md has the budget table, generated from
# config.json). Stages 1-2 are fm-pre-r1's (the first recipe, on rkhs-pretrain); stage 3 grows that
# network into fm-3.4m-r2 (residual head, level/scale inputs) and pretrains it on rkhs-mech. The
# commands name the folder of then: baselines/fm-pre held fm-pre-r1's weights (now baselines/fm-pre-r1).
pretraining:
  stage3: >-
    dynfm train pretrain --dataset rkhs-mech@v1 --model fm-3.4m-r2 --init-from baselines/fm-pre
    --out runs/fm-pre-mech --steps 5000 --batch-size 64 --lr 5e-4 --warmup-steps 200
    --max-seconds 7500 --ckpt-every 250 --val-every 250 --log-every 50 --loss-units data
    --huber-delta 2 --val-metric mse --augment-flip --augment-permute --precision auto
    --threads 1 --seed 3
  stage3_resumed: >-
    the same command with --steps 3500 --max-seconds 6800 (resumed at step 500), then with
    --steps 3000 --max-seconds 6300 (resumed at step 1250), plus
    --release baselines/fm-pre-mech --release-dtype bf16
