/* The entry point libFuzzer calls, and fuzz_replay.c calls for each kept input. */
#ifndef NAV_FUZZ_TARGET_H
#define NAV_FUZZ_TARGET_H

#include <stddef.h>
#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#endif
