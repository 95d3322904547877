// Runs the generator of an imlectl AOTInductor package (`imlectl export aoti`) without Python, on inputs read
// from raw float32 files: the C++ parity check of tests/deploy/test_aoti.py, and the loading code of
// docs/deploy.md. Prints the package's imlectl metadata (JSON) and writes the normalised trajectories.
// Usage: aoti_generator PACKAGE K LATENT_DIM H CONDITION_DIM Z.f32 COND.f32 OUT.f32
#include <ATen/ATen.h>
#include <torch/csrc/inductor/aoti_package/model_package_loader.h>

#include <cstdint>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

static std::vector<float> read_floats(const std::string& path, int64_t count) {
  std::vector<float> values(count);
  std::ifstream file(path, std::ios::binary);
  file.read(reinterpret_cast<char*>(values.data()), count * sizeof(float));
  if (file.gcount() != static_cast<std::streamsize>(count * sizeof(float))) {
    throw std::runtime_error(path + ": expected " + std::to_string(count) + " float32 values");
  }
  return values;
}

int main(int argc, char** argv) {
  if (argc != 9) {
    std::cerr << "usage: aoti_generator PACKAGE K LATENT_DIM H CONDITION_DIM Z.f32 COND.f32 OUT.f32\n";
    return 2;
  }
  const int64_t k = std::stoll(argv[2]), latent = std::stoll(argv[3]), horizon = std::stoll(argv[4]);
  const int64_t condition = std::stoll(argv[5]);
  torch::inductor::AOTIModelPackageLoader loader(argv[1]);  // the package's compiled library, weights inside
  const auto metadata = loader.get_metadata();  // "imlectl": shapes, K, normaliser (docs/deploy.md)
  const auto imlectl = metadata.find("imlectl");
  std::cout << (imlectl == metadata.end() ? "no imlectl metadata" : imlectl->second) << "\n";
  std::vector<float> z = read_floats(argv[6], k * latent * horizon), cond = read_floats(argv[7], k * condition);
  std::vector<at::Tensor> inputs = {
      at::from_blob(z.data(), {k, latent, horizon}, at::kFloat),  // standard-normal latents
      at::from_blob(cond.data(), {k, condition}, at::kFloat),     // the normalised condition
  };
  at::Tensor trajectories = loader.run(inputs)[0].contiguous();  // (K, H, D), normalised
  std::ofstream out(argv[8], std::ios::binary);
  out.write(reinterpret_cast<const char*>(trajectories.data_ptr<float>()), trajectories.numel() * sizeof(float));
  return out.good() ? 0 : 1;
}
