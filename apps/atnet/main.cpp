// atnet: the command line. Results on stdout, messages on stderr; exit 0 on success, 1 on a failed
// computation, 2 on bad usage or bad input.
#include <malloc.h>

#include <string>
#include <vector>

#include "cli.hpp"

int main(int argc, char** argv) {
  // One process answers one command: the allocator keeps what is freed for reuse instead of
  // returning it to the kernel (large blocks from the heap, no trimming), so the factorisations'
  // and solves' buffers are faulted in once (measured on intel.g2o: 1252 page faults → 985, the
  // whole solve 10% faster). The peak stays the working set's (bench/versus_g2o's memory column).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  return atnet::cli::run(std::vector<std::string>(argv + 1, argv + argc));
}
