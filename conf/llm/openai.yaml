# Any OpenAI-compatible chat-completions server (vLLM, SGLang, Ollama, llama.cpp).
# The API key is read from the env var named by api_key_env (a dummy key when unset).
edge:
  backend: openai
  model: Qwen/Qwen3.5-9B       # UAV edge-agent LLM
  base_url: http://127.0.0.1:8000/v1
  api_key_env: OPENAI_API_KEY
  temperature: 0.0
  max_tokens: 32
  timeout_s: 10.0              # deadline of each attempt, the whole answer read [s]
  max_answer_bytes: 65536      # response body read at most (max_tokens is a request); longer: a failed call
  max_retries: 2               # on HTTP 429 / 5xx / timeouts / connection errors
  retry_backoff_s: 0.5         # first back-off, doubled per retry [s]
  max_concurrency: 32          # requests in flight (all prompts of a tick go out at once)
  structured_output: false     # response_format json_schema, where the server supports it
haps:
  backend: openai
  model: Qwen/Qwen3.5-122B     # HAPS meta-controller LLM
  base_url: http://127.0.0.1:8000/v1
  api_key_env: OPENAI_API_KEY
  temperature: 0.0
  max_tokens: 128
  timeout_s: 30.0
  max_answer_bytes: 65536
  max_retries: 2
  retry_backoff_s: 0.5
  max_concurrency: 4
  structured_output: false
