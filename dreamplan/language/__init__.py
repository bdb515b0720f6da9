"""Language: the instruction generator and tokenizer (generator) and the model's word
vocabulary (vocab)."""
