/* Runs a fuzz target on each file named on the command line, without libFuzzer: the regression
 * test for the inputs fuzzing kept, built with any compiler (and its sanitizers, where it has them).
 *
 *   fuzz_replay FILE...      exit 0 when every input passed; a failing one aborts
 */
#include <stdio.h>
#include <stdlib.h>

#include "fuzz_target.h"

#define MAX_INPUT (1u << 20)

int main(int argc, char **argv)
{
    static uint8_t data[MAX_INPUT];
    int i;

    for (i = 1; i < argc; i++) {
        FILE *f = fopen(argv[i], "rb");
        size_t size;
        if (f == NULL) {
            fprintf(stderr, "fuzz_replay: cannot read %s\n", argv[i]);
            return 2;
        }
        size = fread(data, 1, sizeof data, f);
        fclose(f);
        LLVMFuzzerTestOneInput(data, size);
    }
    printf("fuzz_replay: %d inputs passed\n", argc - 1);
    return 0;
}
