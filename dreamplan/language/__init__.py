"""Language: what a sentence means (meaning: lexicon, tokens, grammar, and the rule-based
reader of understanding for what the grammar does not read), the instruction generator
and tokenizer of the training data (generator) and the model's word vocabulary (vocab)."""
