// README's C++ example: read a g2o file, solve it, ask for the AT between two frames.
//   relative FILE FROM TO   prints "x y theta" and the 3x3 covariance, row by row
#include <atnet/atnet.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: relative FILE FROM TO\n");
    return 2;
  }
  auto loaded = atnet::io::read_network<atnet::Pose2>(argv[1]);
  if (!loaded) {
    std::fprintf(stderr, "%s\n", loaded.error().message.c_str());
    return 2;
  }
  auto solution = atnet::graph::Solution2::solve(std::move(loaded->network));
  if (!solution) {
    std::fprintf(stderr, "%s\n", solution.error().message.c_str());
    return 1;
  }
  auto at = solution->relative(argv[2], argv[3]);
  if (!at) {
    std::fprintf(stderr, "%s\n", at.error().message.c_str());
    return 1;
  }
  std::printf("%.17g %.17g %.17g\n", at->mean.x, at->mean.y, at->mean.theta());
  for (int r = 0; r < 3; ++r) {
    std::printf("%.17g %.17g %.17g\n", at->cov(r, 0), at->cov(r, 1), at->cov(r, 2));
  }
  for (const auto& w : solution->warnings()) std::fprintf(stderr, "warning: %s\n", w.c_str());
  return 0;
}
