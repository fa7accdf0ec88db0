// The JavaScript linter of make test and make lint (eslint, pinned in package-lock.json).
// The pages' modules run in the browser, the tests and the client benchmark in node;
// vendored three.js and the font are not ours to lint.
import js from '@eslint/js';
import globals from 'globals';

export default [
  { ignores: ['**/vendor/**', 'node_modules/**', '.venv/**', 'tests/artifacts/**'] },
  js.configs.recommended,
  { rules: { 'no-unused-vars': ['error', { argsIgnorePattern: '^_', caughtErrors: 'none' }] } },
  {
    files: ['study/**/*.js'],
    languageOptions: { ecmaVersion: 2022, sourceType: 'module', globals: globals.browser },
  },
  {
    files: ['tests/**/*.mjs', 'benchmarks/**/*.mjs', 'eslint.config.mjs'],
    languageOptions: { ecmaVersion: 2022, sourceType: 'module', globals: globals.node },
  },
];
