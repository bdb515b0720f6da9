"""Language: what a sentence means (meaning: lexicon, tokens, grammar, reference), the
instruction generator and tokenizer of the training data (generator) and the model's word
vocabulary (vocab)."""
