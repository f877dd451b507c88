# examples are added by later issues
