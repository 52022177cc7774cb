# CPU smoke run on the tiny offline Qwen2.5-VL (unograsp.train.tiny_qwen). Pass
# --model_name_or_path, --bench and --output_dir.
model_name_or_path: ""
bench: ""
setting: som
min_pixels: 3136
max_pixels: 12544            # 16*28*28: a few image tokens
eval_at_end: true
eval_max_new_tokens: 16
eval_batch_size: 2
output_dir: ""
num_train_epochs: 1
max_steps: 2
learning_rate: 1.0e-3
per_device_train_batch_size: 2
lr_scheduler_type: cosine
warmup_steps: 0.03
max_grad_norm: 1.0
bf16: true                   # exercises the automatic CPU fallback
max_length: 8192
completion_only_loss: true
logging_steps: 1
save_strategy: steps
save_steps: 1
report_to: none
seed: 42
dataloader_num_workers: 0
dataloader_pin_memory: false    # CPU runs: nothing to pin
