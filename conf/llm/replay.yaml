# Answers from a recorded llm_transcript.jsonl, keyed by a hash of the prompt.
edge:
  backend: replay
  transcript: ???
haps:
  backend: replay
  transcript: ${llm.edge.transcript}
