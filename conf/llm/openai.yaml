# Any OpenAI-compatible chat-completions server (vLLM, SGLang, Ollama, llama.cpp).
edge:
  backend: openai
  model: Qwen/Qwen3.5-9B       # UAV edge-agent LLM
  base_url: http://127.0.0.1:8000/v1
  api_key_env: OPENAI_API_KEY
  temperature: 0.0
  max_tokens: 32
  timeout_s: 10.0
haps:
  backend: openai
  model: Qwen/Qwen3.5-122B     # HAPS meta-controller LLM
  base_url: http://127.0.0.1:8000/v1
  api_key_env: OPENAI_API_KEY
  temperature: 0.0
  max_tokens: 128
  timeout_s: 30.0
