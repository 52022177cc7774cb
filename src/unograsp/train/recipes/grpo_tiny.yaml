# CPU smoke run of GRPO on the tiny offline Qwen2.5-VL. Pass --model_name_or_path, --bench, --output_dir.
model_name_or_path: ""
bench: ""
setting: som
min_pixels: 3136
max_pixels: 12544
reward_protocol: official
eval_at_end: false
output_dir: ""
num_train_epochs: 1
max_steps: 2
learning_rate: 1.0e-3
per_device_train_batch_size: 4
gradient_accumulation_steps: 1
num_generations: 2
max_completion_length: 16
beta: 0.04
loss_type: grpo
temperature: 1.0
top_p: 0.9
reward_weights: [1.0, 1.0]
bf16: true
logging_steps: 1
save_strategy: "no"
report_to: none
seed: 42
dataloader_pin_memory: false    # CPU runs: nothing to pin
