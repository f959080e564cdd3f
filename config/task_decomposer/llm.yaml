# task_decomposer_node with the llm backend: a ROS parameters file (--params-file, or params_file: in a graph).
# Any OpenAI-compatible chat-completions server works: llama.cpp's llama-server, vLLM, a hosted API.
# The key is read from the environment variable named here, never from this file; answers are recorded in
# llm_cache_dir, so a run replays offline.  With llm_fallback: rules a dead server or invalid answers fall back
# to the offline rules (the response's backend_used says which answered).
task_decomposer:
  ros__parameters:
    backend: llm
    llm_base_url: http://127.0.0.1:8080/v1
    llm_model: default
    llm_api_key_env: OPENAI_API_KEY
    llm_timeout_s: 60.0
    llm_max_attempts: 3
    llm_cache_dir: out/llm_cache
    llm_fallback: rules
    llm_structured_output: true
    llm_seed: 0
